//! Loss of lock at pipeline level (issue 9 item 4): a UAV capture of three cells in which one tower
//! fades out for 3 s and comes back, streamed through the whole pipeline (acquisition, one tracker per
//! cell, base differencing, EKF): the loss is declared, the faded cell gives no locked pseudorange while
//! gone, it is re-acquired after its return while the others are tracked on every frame, and the EKF
//! navigates throughout. Then a clean capture streamed for minutes must never lose lock.
//!
//! The captures are synthesised in-process as the pipeline reads them (`receiver::synth`'s streaming
//! engine behind a `SampleSource`): constant memory, no file, the real pipeline from the source on.

use crate::track_common;

use cellnav::pipeline::sink::Sink;
use cellnav::pipeline::{self, BaseInput, Config, NavSetup};
use navigator::navigate::{NavEpoch, TowerPosition};
use num_complex::Complex64;
use receiver::iq::{Datatype, SampleChunk};
use receiver::source::{Next, SampleSource, StreamEnd, StreamInfo};
use receiver::synth::{Channel, Path, StaticChannel, Synthesizer};
use receiver::time::Timestamp;
use receiver::track::{Epoch, LockEvent};
use receiver::Complex32;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use track_common::{cell, config, engine_with_channel};

const C: f64 = 299_792_458.0;
/// 15 PRB at 3.84 Msps: at 6 PRB the differenced pseudoranges of three cells (each the others'
/// interference) have 10-16 m of noise, too much for an EKF figure; 15 PRB gives 2-3 m.
const FS: f64 = 3.84e6;
const N_RB: u16 = 15;
/// Centre frequency, Hz (band 1). Known, as from a SigMF capture or `--freq`: the tracker then
/// predicts the code Doppler from the carrier; without it, it coasts a lost cell on the rate its DLL
/// learnt, which drifts over a 3 s fade (see docs/pipeline.md).
const FC: f64 = 1955e6;
/// UNIX time of sample 0 (2026-12-01T12:00:00Z).
const T0: f64 = 1_796_126_400.0;
/// Frame period, s.
const FRAME_S: f64 = 0.01;
/// Towers (PCI, ENU position, m; N_ID_2 = PCI mod 3 and the CRS shift PCI mod 6 all differ) and the
/// power of each cell relative to the first, dB. The first is the one that fades. Three: at 6 PRB the
/// cells' data is the others' interference, and with a fourth the weakest cell's summed pilot SINR
/// nears the tracker's threshold (it then misses ~1.6% of its frames with no fade at all).
const TOWERS: [(u16, [f64; 3], f64); 3] = [
    (17, [1500.0, 200.0, 30.0], 0.0),
    (250, [-300.0, 2400.0, 35.0], -1.0),
    (99, [-2200.0, -900.0, 25.0], -2.0),
];
/// Cells in the capture.
const N: u64 = TOWERS.len() as u64;
const BASE: [f64; 3] = [0.0, 0.0, 10.0];
const UAV: [f64; 3] = [120.0, 60.0, 40.0];
/// The fade of the first tower, transmit time s: 80 dB down (far under the noise) over this span.
const FADE_FROM_S: f64 = 2.0;
const FADE_UNTIL_S: f64 = 5.0;
const DURATION_MS: f64 = 7_000.0;
/// Per-RE SNR of the strongest cell, dB.
const SNR_DB: f64 = 15.0;
/// Loss must be declared within this of the fade: the tracker's 10 missed frames (100 ms,
/// TrackConfig::loss_frames) plus one frame of margin for the frame the fade starts inside.
const LOSS_WITHIN_S: f64 = 0.12;
/// Re-lock must follow the return within this: the PSS search runs every 100 ms while lost
/// (TrackConfig::reacq_interval_frames), then 2 frames to lock; 0.5 s is issue 4's figure
/// (receiver/tests/it/track_fade.rs holds the tracker alone to the same).
const RELOCK_WITHIN_S: f64 = 0.5;

/// Largest position error allowed, m: the differenced pseudoranges at 15 PRB have ~2-3 m of noise
/// each (measured: sd 2.0-3.2 m), three towers and a 3 m GNSS fix once a second keep the EKF within
/// ~2 m; 5 m is far under what a wrongly used faded tower would cause (its rows would be off by
/// hundreds of metres of noise delay).
const POS_ERR_MAX_M: f64 = 5.0;

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Delay of tower `i` at `pos`, samples.
fn delay(i: usize, pos: [f64; 3]) -> f64 {
    dist(pos, TOWERS[i].1) / C * FS
}

/// The first tower's path at `delay_s`, 80 dB down over [FADE_FROM_S, FADE_UNTIL_S).
struct Fade {
    delay_s: f64,
}

impl Channel for Fade {
    fn paths_at(&mut self, t: f64, out: &mut Vec<Path>) {
        out.clear();
        let faded = (FADE_FROM_S..FADE_UNTIL_S).contains(&t);
        out.push(Path {
            delay_s: self.delay_s,
            gain: Complex64::new(if faded { 1e-4 } else { 1.0 }, 0.0),
        });
    }
}

/// The streaming synthesiser of the cells seen from `pos`, the first faded when `fade`.
fn engine(pos: [f64; 3], fade: bool, duration_ms: f64, seed: u64) -> Synthesizer {
    let cells = (0..TOWERS.len())
        .map(|i| {
            let mut c = cell(TOWERS[i].0, N_RB, delay(i, pos));
            c.power_db = TOWERS[i].2;
            c
        })
        .collect();
    let mut cfg = config(cells, duration_ms, Some(SNR_DB), Some(FC));
    cfg.seed = seed;
    let d = delay(0, pos) / FS;
    let ch: Box<dyn Channel> = if fade {
        Box::new(Fade { delay_s: d })
    } else {
        Box::new(StaticChannel::los(d))
    };
    engine_with_channel(&cfg, 0, ch).0
}

/// A `SampleSource` reading the synthesiser as it runs (not live: the pipeline's backpressure paces
/// it, so the test does not depend on the machine's speed).
struct SynthSource {
    synth: Synthesizer,
    info: StreamInfo,
    pending: Vec<Complex32>,
    block: Vec<Complex32>,
    next_sample: u64,
    fs: f64,
}

impl std::fmt::Debug for SynthSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SynthSource")
            .field("next_sample", &self.next_sample)
            .finish()
    }
}

impl SynthSource {
    fn new(synth: Synthesizer, name: &str) -> Box<Self> {
        Box::new(SynthSource {
            synth,
            info: StreamInfo {
                name: name.into(),
                sample_rate: FS,
                center_frequency: Some(FC),
                datatype: Datatype::Cf32Le,
                live: false,
            },
            pending: Vec::new(),
            block: Vec::new(),
            next_sample: 0,
            fs: FS,
        })
    }
}

impl SampleSource for SynthSource {
    fn info(&self) -> &StreamInfo {
        &self.info
    }
    fn next(&mut self, max: usize) -> receiver::Result<Next> {
        while self.pending.len() < max && self.synth.next_block(&mut self.block)? {
            self.pending.extend_from_slice(&self.block);
        }
        if self.pending.is_empty() {
            return Ok(Next::End(StreamEnd::Eof));
        }
        let n = max.min(self.pending.len());
        let samples: Vec<Complex32> = self.pending.drain(..n).collect();
        let c = SampleChunk {
            first_sample: self.next_sample,
            time: Timestamp::new(T0 as i64, 0.0).at_sample(self.next_sample, self.fs),
            gap_before: None,
            non_finite: 0,
            samples,
        };
        self.next_sample += n as u64;
        Ok(Next::Chunk(c))
    }
}

/// What the sink saw.
#[derive(Default)]
struct Seen {
    rows: Vec<Epoch>,
    events: Vec<LockEvent>,
    nav: Vec<NavEpoch>,
}

struct Collect(Arc<Mutex<Seen>>);

impl Sink for Collect {
    fn pseudorange(&mut self, e: &Epoch) -> cellnav::Result<()> {
        self.0.lock().expect("lock").rows.push(e.clone());
        Ok(())
    }
    fn nav(&mut self, e: &NavEpoch) -> cellnav::Result<()> {
        self.0.lock().expect("lock").nav.push(e.clone());
        Ok(())
    }
    fn lock_event(&mut self, ev: &LockEvent) -> cellnav::Result<()> {
        self.0.lock().expect("lock").events.push(*ev);
        Ok(())
    }
    fn finish(&mut self) -> cellnav::Result<()> {
        Ok(())
    }
}

fn cfg_default() -> Config {
    Config {
        stats_every: None,
        ..Config::default()
    }
}

fn run(src: Box<SynthSource>, nav: Option<NavSetup>) -> (pipeline::RunReport, Arc<Mutex<Seen>>) {
    let seen = Arc::new(Mutex::new(Seen::default()));
    let rep = pipeline::run(
        src,
        &cfg_default(),
        nav,
        Box::new(Collect(seen.clone())),
        Arc::new(AtomicBool::new(false)),
    )
    .expect("pipeline runs");
    (rep, seen)
}

/// The EKF on the base's rows and GNSS fixes of the true position once a second.
fn nav_setup(base_rows: Vec<navigator::track::TrackRow>, secs: f64) -> NavSetup {
    let model = navigator::model::FilterConfig::default()
        .validate()
        .expect("model");
    let towers = TOWERS
        .iter()
        .map(|&(pci, pos_m, _)| TowerPosition { pci, pos_m })
        .collect();
    let gnss = (0..secs as usize)
        .map(|k| navigator::ekf::GnssFix {
            t_s: T0 + k as f64,
            pos_m: UAV,
            sigma_h_m: 3.0,
            sigma_v_m: 5.0,
        })
        .collect();
    NavSetup {
        navigator: navigator::online::OnlineNavigator::new(model, towers, BASE, 0.0, None),
        gnss,
        base: BaseInput::Rows(base_rows),
    }
}

/// Receive time of the first tower's frame that starts at transmit time `t_tx` seen from the UAV.
fn rx_time(t_tx: f64) -> f64 {
    T0 + t_tx + delay(0, UAV) / FS
}

#[test]
fn a_tower_faded_for_3_s_is_declared_lost_invalidated_and_reacquired_while_the_others_track() {
    // The base sees every tower throughout.
    let (brep, bseen) = run(
        SynthSource::new(engine(BASE, false, DURATION_MS, 11), "base"),
        None,
    );
    assert_eq!(brep.stats.cells, N, "base cells: {:?}", brep.cells);
    let base_rows: Vec<_> = bseen
        .lock()
        .expect("lock")
        .rows
        .iter()
        .map(cellnav::pipeline::navigation::track_row)
        .collect();
    let (rep, seen) = run(
        SynthSource::new(engine(UAV, true, DURATION_MS, 7), "uav"),
        Some(nav_setup(base_rows, DURATION_MS * 1e-3)),
    );
    let seen = seen.lock().expect("lock");
    let s = &rep.stats;
    println!("{s:?}\n{:?}", rep.counters);
    assert_eq!(s.cells, N, "UAV cells: {:?}", rep.cells);
    let faded = TOWERS[0].0;
    let frame_time = |fss: u64| T0 + fss as f64 / FS;

    // Loss declared once, for the faded cell only, within LOSS_WITHIN_S of the fade.
    let lost: Vec<(u16, f64)> = seen
        .events
        .iter()
        .filter_map(|e| match *e {
            LockEvent::Lost {
                pci,
                frame_start_sample,
            } => Some((pci, frame_time(frame_start_sample))),
            _ => None,
        })
        .collect();
    let relocks: Vec<f64> = seen
        .events
        .iter()
        .filter_map(|e| match *e {
            LockEvent::Locked {
                pci,
                frame_start_sample,
            } if pci == faded && frame_time(frame_start_sample) > rx_time(FADE_FROM_S) => {
                Some(frame_time(frame_start_sample))
            }
            _ => None,
        })
        .collect();
    println!("losses {lost:?}; re-locks of PCI {faded} at {relocks:?}");
    assert_eq!(lost.len(), 1, "one loss of lock: {lost:?}");
    assert_eq!(s.losses_of_lock, 1);
    let (pci, t_lost) = lost[0];
    assert_eq!(pci, faded);
    let after = t_lost - rx_time(FADE_FROM_S);
    assert!(
        after > 0.0 && after <= LOSS_WITHIN_S,
        "loss declared {after:.3} s after the fade"
    );

    // Invalidated (SPEC section 6: `locked` 0 marks a row the navigator does not use): no locked
    // pseudorange of the faded cell from a frame inside the fade.
    let rows_of = |pci: u16| -> Vec<&Epoch> { seen.rows.iter().filter(|e| e.pci == pci).collect() };
    let inside: Vec<(f64, bool)> = rows_of(faded)
        .iter()
        .filter(|e| {
            let t = e.t.as_f64();
            t >= rx_time(FADE_FROM_S) && t < rx_time(FADE_UNTIL_S) - FRAME_S
        })
        .map(|e| (e.t.as_f64() - T0, e.locked))
        .collect();
    println!("PCI {faded} rows inside the fade (t, locked): {inside:?}");
    assert!(
        inside.iter().all(|r| !r.1),
        "locked rows inside the fade: {inside:?}"
    );

    // Re-acquired after the return; then locked on every frame to the end.
    let relock = relocks
        .first()
        .copied()
        .expect("re-locked after the return");
    let took = relock - rx_time(FADE_UNTIL_S);
    println!(
        "PCI {faded}: lost {after:.3} s after the fade, re-locked {took:.3} s after the return"
    );
    assert!(
        took > -FRAME_S && took <= RELOCK_WITHIN_S,
        "re-locked {took:.3} s after the return"
    );
    let tail: Vec<&Epoch> = rows_of(faded)
        .into_iter()
        .filter(|e| e.t.as_f64() > relock + 2.0 * FRAME_S)
        .collect();
    let end = T0 + DURATION_MS * 1e-3;
    let want = ((end - relock) / FRAME_S) as usize - 4;
    assert!(
        tail.len() >= want && tail.iter().all(|e| e.locked),
        "after the re-lock: {} locked rows of >= {want}",
        tail.iter().filter(|e| e.locked).count()
    );

    // The other cells: locked on every frame from their first lock to the end, through the fade.
    for &(pci, _, _) in &TOWERS[1..] {
        let r = rows_of(pci);
        let first = r.iter().position(|e| e.locked).expect("locked");
        let locked = &r[first..];
        let worst_gap = locked
            .windows(2)
            .map(|w| w[1].t.as_f64() - w[0].t.as_f64())
            .fold(0.0, f64::max);
        let t_first = locked[0].t.as_f64() - T0;
        println!(
            "PCI {pci}: {} rows locked from {t_first:.3} s, largest step {:.1} ms",
            locked.len(),
            worst_gap * 1e3
        );
        assert!(locked.iter().all(|e| e.locked), "PCI {pci} unlocked rows");
        assert!(worst_gap < 1.5 * FRAME_S, "PCI {pci}: a frame missing");
        assert!(t_first < 0.3, "PCI {pci} first locked at {t_first} s");
        let last = locked.last().map_or(0.0, |e| end - e.t.as_f64());
        assert!(last < 3.0 * FRAME_S, "PCI {pci} ends {last} s early");
    }

    // The EKF: an epoch per frame, the faded tower out of it during the fade and back after, the
    // others used throughout, the position near the truth.
    let nav = &seen.nav;
    let frames = (DURATION_MS * 1e-3 / FRAME_S) as usize;
    assert!(
        nav.len() + 30 >= frames,
        "{} nav epochs of ~{frames}",
        nav.len()
    );
    let mut worst = [0.0f64; 3];
    let phase = |t: f64| -> usize {
        if t < rx_time(FADE_FROM_S) {
            0
        } else if t < rx_time(FADE_UNTIL_S) + RELOCK_WITHIN_S + 0.1 {
            1
        } else {
            2
        }
    };
    for e in nav.iter().filter(|e| e.t_s - T0 > 1.0) {
        let p = phase(e.t_s);
        let err = dist([e.x[0], e.x[1], e.x[2]], UAV);
        assert!(err.is_finite(), "position at {}", e.t_s - T0);
        worst[p] = worst[p].max(err);
        let in_fade = e.t_s > rx_time(FADE_FROM_S) + LOSS_WITHIN_S && e.t_s < rx_time(FADE_UNTIL_S);
        if in_fade {
            assert!(
                u64::from(e.used) < N,
                "the faded tower used at {}",
                e.t_s - T0
            );
        }
        if p != 1 || in_fade {
            assert!(
                u64::from(e.used) >= N - 1,
                "{} towers used at {}",
                e.used,
                e.t_s - T0
            );
        }
    }
    let used_after = nav
        .iter()
        .filter(|e| e.t_s > rx_time(FADE_UNTIL_S) + RELOCK_WITHIN_S + 0.1)
        .filter(|e| u64::from(e.used) == N)
        .count();
    println!(
        "EKF: {} epochs; worst position error before / during / after the fade {:.2} / {:.2} / {:.2} m; \
         all towers used in {used_after} epochs after the return",
        nav.len(),
        worst[0],
        worst[1],
        worst[2]
    );
    assert!(used_after > 100, "the faded tower never used again");
    for w in worst {
        assert!(w < POS_ERR_MAX_M, "position error {w:.2} m");
    }
}

/// Seconds of the clean capture: `CELLNAV_CLEAN_S` (600 for issue 9's 10 minutes), default 60.
fn clean_seconds() -> f64 {
    std::env::var("CELLNAV_CLEAN_S")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(60.0)
}

/// Checks rows as they come (a 10-minute run is 60 000 rows): every frame one locked row.
#[derive(Default)]
struct Continuity {
    rows: u64,
    unlocked_after_first_lock: u64,
    first_t: Option<f64>,
    last_t: f64,
    largest_step_s: f64,
    events: Vec<LockEvent>,
}

struct Check(Arc<Mutex<Continuity>>);

impl Sink for Check {
    fn pseudorange(&mut self, e: &Epoch) -> cellnav::Result<()> {
        let mut c = self.0.lock().expect("lock");
        let t = e.t.as_f64();
        c.rows += 1;
        match c.first_t {
            None if e.locked => c.first_t = Some(t),
            None => {}
            Some(_) => {
                c.largest_step_s = c.largest_step_s.max(t - c.last_t);
                c.unlocked_after_first_lock += u64::from(!e.locked);
            }
        }
        c.last_t = t;
        Ok(())
    }
    fn nav(&mut self, _e: &NavEpoch) -> cellnav::Result<()> {
        Ok(())
    }
    fn lock_event(&mut self, ev: &LockEvent) -> cellnav::Result<()> {
        self.0.lock().expect("lock").events.push(*ev);
        Ok(())
    }
    fn finish(&mut self) -> cellnav::Result<()> {
        Ok(())
    }
}

#[test]
fn a_clean_capture_streams_for_minutes_without_a_false_loss_of_lock() {
    // One cell at 6 PRB, 1.92 Msps (the cheapest rate: 10 minutes run in about a minute), 20 dB.
    let secs = clean_seconds();
    let mut c = cell(TOWERS[0].0, 6, 7.3);
    c.power_db = 0.0;
    let mut cfg = config(vec![c.clone()], secs * 1e3, Some(20.0), Some(FC));
    cfg.seed = 5;
    let fs = 1.92e6;
    let synth = engine_with_channel(&cfg, 0, Box::new(StaticChannel::los(7.3 / fs))).0;
    let mut src = SynthSource::new(synth, "clean");
    src.info.sample_rate = fs;
    src.fs = fs;
    let seen = Arc::new(Mutex::new(Continuity::default()));
    let t = std::time::Instant::now();
    let rep = pipeline::run(
        src,
        &cfg_default(),
        None,
        Box::new(Check(seen.clone())),
        Arc::new(AtomicBool::new(false)),
    )
    .expect("pipeline runs");
    let wall = t.elapsed().as_secs_f64();
    let c = seen.lock().expect("lock");
    let frames = (secs / FRAME_S).round() as u64;
    println!(
        "clean {secs} s: {} rows of {frames} frames, first locked row at {:.3} s, largest step {:.1} ms, \
         {} unlocked rows after the first lock, events {:?}, losses {}; {wall:.1} s wall",
        c.rows,
        c.first_t.map_or(f64::NAN, |t| t - T0),
        c.largest_step_s * 1e3,
        c.unlocked_after_first_lock,
        c.events,
        rep.stats.losses_of_lock
    );
    assert_eq!(rep.stats.cells, 1);
    assert_eq!(
        rep.stats.losses_of_lock, 0,
        "false loss of lock: {:?}",
        c.events
    );
    assert_eq!(rep.stats.locks, 1, "{:?}", c.events);
    assert_eq!(c.unlocked_after_first_lock, 0);
    assert!(c.largest_step_s < 1.5 * FRAME_S, "a frame without a row");
    // Every frame a row: all but the last one or two (the capture ends inside them).
    assert!(
        c.rows + 2 >= frames && c.rows <= frames,
        "{} rows of {frames}",
        c.rows
    );
}
