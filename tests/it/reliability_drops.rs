//! Tagged sample drops in a stream (issue 9 item 1): a source that knows it lost 1, 100 or 1920
//! samples (a UHD overflow with time stamps) must get the gap reported exactly and the timing kept.
//!
//! The drop is injected through the real pipeline: a source wrapper removes N samples from a synthetic
//! capture and tags the next chunk with the gap, as the UHD source does (`first_sample` counts the
//! missing samples, `gap_before` says how many). Each run is compared with the same stream without the
//! drop: the pseudoranges after the gap must continue it (no 1-sample or 100-sample jump) and the
//! position must stay within 3 sigma of it.

use cellnav::pipeline::navigation::track_row;
use cellnav::pipeline::sink::Sink;
use cellnav::pipeline::{self, BaseInput, Config, NavSetup, RunReport};
use navigator::ekf::GnssFix;
use navigator::model::FilterConfig;
use navigator::navigate::{NavEpoch, TowerPosition};
use navigator::online::OnlineNavigator;
use navigator::track::TrackRow;
use receiver::iq::{Datatype, Gap, SampleChunk};
use receiver::source::{Next, SampleSource, StreamEnd, StreamInfo};
use receiver::time::Timestamp;
use receiver::track::Epoch;
use receiver::Complex32;
use std::path::Path;
use std::process::Command;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex, OnceLock};

const C: f64 = 299_792_458.0;
const FS: f64 = 7.68e6;
/// UNIX time of 2026-12-01T12:00:00Z, the captures' start.
const T0_S: i64 = 1_796_126_400;
const DATETIME: &str = "2026-12-01T12:00:00Z";
const TOWERS: [(u16, [f64; 3]); 3] = [
    (17, [500.0, 0.0, 30.0]),
    (250, [0.0, 800.0, 30.0]),
    (303, [-600.0, -400.0, 25.0]),
];
const BASE: [f64; 3] = [0.0, 0.0, 10.0];
const UAV: [f64; 3] = [100.0, 50.0, 40.0];
/// Capture length, ms: the 200 ms acquisition window, and 100 frames around the gap.
const CAPTURE_MS: u32 = 1200;
/// Where the samples go missing: 0.6 s in (frame 60), 2800 samples into the frame, so that the
/// 1920-sample drop takes the frame's SSS and PSS (symbols 5 and 6 of slot 0, samples 2744-3840);
/// not on a chunk boundary (chunks are 4 ms = 30 720 samples), so no drop is a whole number of chunks.
const GAP_AT: u64 = 4_608_000 + 2_800;
/// The drops of issue 9 item 1, samples.
const DROPS: [u64; 3] = [1, 100, 1920];
/// Largest pseudorange change a drop may cause against the same stream without it, in samples: a
/// tenth of the smallest misalignment item 1 must rule out (a 1-sample jump, 39 m at 7.68 Msps).
const ALIGN_TOL_SAMPLES: f64 = 0.1;
/// Largest position change a drop may cause, in 1-sigma of the run without it (issue 9 item 1).
const JUMP_SIGMA: f64 = 3.0;

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// A synthetic capture of the three towers seen from `pos`; returns its samples.
fn synth(dir: &Path, name: &str, pos: [f64; 3], seed: u32) -> Vec<Complex32> {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_cellnav"));
    cmd.args(["synth", "--out", &dir.join(name).display().to_string()]);
    for (pci, t) in TOWERS {
        cmd.args([
            "--cell",
            &format!("pci={pci},n_rb=25,delay={}", dist(pos, t) / C * FS),
        ]);
    }
    cmd.args(["--rate", "7.68e6", "--snr-db", "20", "--freq", "1955e6"])
        .args(["--datetime", DATETIME, "--seed", &seed.to_string()])
        .args(["--duration-ms", &CAPTURE_MS.to_string()]);
    let out = cmd.output().expect("runs");
    assert!(
        out.status.success(),
        "synth: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    receiver::iq::read_capture(&dir.join(format!("{name}.sigmf-meta")))
        .expect("reads")
        .1
}

/// A stream from memory that loses `drop` samples at `at`, and says so as a radio with time stamps
/// does: the next chunk's index counts them and it carries `gap_before`.
#[derive(Debug)]
struct Dropping {
    x: Arc<Vec<Complex32>>,
    pos: u64,
    at: u64,
    drop: u64,
    /// Tag the drop (a radio with time stamps); false: the samples vanish unannounced (a slip).
    tagged: bool,
    info: StreamInfo,
}

impl Dropping {
    fn new(x: Arc<Vec<Complex32>>, at: u64, drop: u64) -> Box<Self> {
        Box::new(Dropping {
            x,
            pos: 0,
            at,
            drop,
            tagged: true,
            info: StreamInfo {
                name: "dropping".into(),
                sample_rate: FS,
                center_frequency: Some(1955e6),
                datatype: Datatype::Ci16Le,
                live: true,
            },
        })
    }
}

impl SampleSource for Dropping {
    fn info(&self) -> &StreamInfo {
        &self.info
    }
    fn next(&mut self, max: usize) -> receiver::Result<Next> {
        let len = self.x.len() as u64;
        let mut gap_before = None;
        if self.drop > 0 && self.pos == self.at {
            self.pos += self.drop;
            gap_before = Some(Gap { samples: self.drop });
        }
        if self.pos >= len {
            return Ok(Next::End(StreamEnd::Eof));
        }
        let mut end = (self.pos + max as u64).min(len);
        if self.drop > 0 && self.pos < self.at {
            end = end.min(self.at);
        }
        // An unannounced drop: the indices close over the missing samples.
        let index = if !self.tagged && self.pos > self.at {
            self.pos - self.drop
        } else {
            self.pos
        };
        let c = SampleChunk {
            first_sample: index,
            time: Timestamp::new(T0_S, 0.0).at_sample(index, FS),
            gap_before: gap_before.filter(|_| self.tagged),
            non_finite: 0,
            samples: self.x[self.pos as usize..end as usize].to_vec(),
        };
        self.pos = end;
        Ok(Next::Chunk(c))
    }
}

#[derive(Default)]
struct Collected {
    pr: Vec<Epoch>,
    nav: Vec<NavEpoch>,
}

struct Collect(Arc<Mutex<Collected>>);

impl Sink for Collect {
    fn pseudorange(&mut self, e: &Epoch) -> cellnav::Result<()> {
        self.0.lock().expect("lock").pr.push(e.clone());
        Ok(())
    }
    fn nav(&mut self, e: &NavEpoch) -> cellnav::Result<()> {
        self.0.lock().expect("lock").nav.push(e.clone());
        Ok(())
    }
    fn finish(&mut self) -> cellnav::Result<()> {
        Ok(())
    }
}

/// Every log line of the process (the pipeline logs from its own threads, so the subscriber is the
/// global one).
fn log() -> &'static Mutex<Vec<u8>> {
    static LOG: OnceLock<Mutex<Vec<u8>>> = OnceLock::new();
    LOG.get_or_init(|| {
        struct W;
        impl std::io::Write for W {
            fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
                if let Some(l) = LOG.get() {
                    l.lock().expect("lock").extend_from_slice(b);
                }
                Ok(b.len())
            }
            fn flush(&mut self) -> std::io::Result<()> {
                Ok(())
            }
        }
        let sub = tracing_subscriber::fmt()
            .with_writer(|| W)
            .with_ansi(false)
            .with_max_level(tracing::Level::WARN)
            .finish();
        let _ = tracing::subscriber::set_global_default(sub);
        Mutex::new(Vec::new())
    })
}

fn cfg() -> Config {
    Config {
        start_time: Some(Timestamp::new(T0_S, 0.0)),
        stats_every: None,
        drop_when_behind: false,
        ..Config::default()
    }
}

fn run(src: Box<dyn SampleSource>, nav: Option<NavSetup>) -> (RunReport, Collected) {
    let out = Arc::new(Mutex::new(Collected::default()));
    let rep = pipeline::run(
        src,
        &cfg(),
        nav,
        Box::new(Collect(out.clone())),
        Arc::new(AtomicBool::new(false)),
    )
    .expect("runs");
    let c = std::mem::take(&mut *out.lock().expect("lock"));
    (rep, c)
}

fn nav_setup(base: &[TrackRow]) -> NavSetup {
    let model = FilterConfig::default().validate().expect("default model");
    let towers = TOWERS
        .iter()
        .map(|&(pci, pos_m)| TowerPosition { pci, pos_m })
        .collect();
    NavSetup {
        navigator: OnlineNavigator::new(model, towers, BASE, 0.0, None),
        gnss: vec![GnssFix {
            t_s: T0_S as f64,
            pos_m: [102.0, 48.0, 41.0],
            sigma_h_m: 3.0,
            sigma_v_m: 5.0,
        }],
        base: BaseInput::Rows(base.to_vec()),
    }
}

/// How a run with a drop compares with the run without it, from the frame of the gap on.
#[derive(Debug, Default)]
struct Change {
    /// Pseudoranges after the gap, of how many without the drop, and how many of them have no frame
    /// of the same PCI and SFN without the drop.
    pr: usize,
    pr_expected: usize,
    pr_unmatched: usize,
    /// Largest pseudorange change, m.
    worst_pr_m: f64,
    epochs: usize,
    /// Largest position change on any axis, in that axis's 1-sigma of the run without the drop.
    worst_sigma: f64,
}

fn change(reference: &Collected, got: &Collected, t_gap: f64) -> Change {
    let mut c = Change::default();
    let after = |t: f64| t > t_gap - 0.01;
    c.pr_expected = reference.pr.iter().filter(|e| after(e.t.as_f64())).count();
    for e in got.pr.iter().filter(|e| after(e.t.as_f64())) {
        c.pr += 1;
        match reference
            .pr
            .iter()
            .find(|r| r.pci == e.pci && r.sfn == e.sfn)
        {
            Some(r) => c.worst_pr_m = c.worst_pr_m.max((e.pseudorange_m - r.pseudorange_m).abs()),
            None => c.pr_unmatched += 1,
        }
    }
    for e in got.nav.iter().filter(|e| after(e.t_s)) {
        let Some(r) = reference.nav.iter().find(|r| (r.t_s - e.t_s).abs() < 1e-6) else {
            continue;
        };
        let sig = r.sigma_m();
        for (k, s) in sig.iter().enumerate() {
            c.worst_sigma = c.worst_sigma.max((e.x[k] - r.x[k]).abs() / s);
        }
        c.epochs += 1;
    }
    c
}

#[test]
fn tagged_drops_of_1_100_and_1920_samples_are_reported_exactly_and_keep_the_timing() {
    let log = log();
    let dir = tempfile::tempdir().expect("tempdir");
    let uav = Arc::new(synth(dir.path(), "uav", UAV, 5));
    let base_x = Arc::new(synth(dir.path(), "base", BASE, 6));
    let (_, b) = run(Dropping::new(base_x, 0, 0), None);
    let base: Vec<TrackRow> = b.pr.iter().map(track_row).collect();
    let (ref_rep, reference) = run(
        Dropping::new(uav.clone(), GAP_AT, 0),
        Some(nav_setup(&base)),
    );
    let pcis: Vec<u16> = ref_rep.cells.iter().map(|c| c.pci).collect();
    assert_eq!(pcis.len(), TOWERS.len(), "cells found: {pcis:?}");
    assert!(
        reference.nav.len() > 80,
        "the reference run gave {} epochs",
        reference.nav.len()
    );
    let ref_steps = ref_rep.counters.as_ref().map_or(0, |c| c.clock_steps);
    let t_gap = Timestamp::new(T0_S, 0.0).at_sample(GAP_AT, FS).as_f64();
    let sample_m = C / FS;

    // The control: one sample lost without a tag (item 2's slip) is the jump these checks must see.
    let mut slip = Dropping::new(uav.clone(), GAP_AT, 1);
    slip.tagged = false;
    let (_, got) = run(slip, Some(nav_setup(&base)));
    let c = change(&reference, &got, t_gap);
    println!(
        "control, an untagged 1-sample slip: largest pseudorange change {:.2} m ({:.3} samples)",
        c.worst_pr_m,
        c.worst_pr_m / sample_m
    );
    assert!(
        c.worst_pr_m > 0.5 * sample_m,
        "the checks do not see a 1-sample slip: {c:?}"
    );

    for n in DROPS {
        log.lock().expect("lock").clear();
        let (rep, got) = run(
            Dropping::new(uav.clone(), GAP_AT, n),
            Some(nav_setup(&base)),
        );
        let s = &rep.stats;
        // Reported exactly: the run's counters, and one log event per cell with the count and place.
        assert_eq!(s.source_gap_samples, n, "{s:?}");
        assert_eq!(s.samples_in, uav.len() as u64 - n, "{s:?}");
        assert_eq!(s.dropped_samples, 0, "{s:?}");
        let text = String::from_utf8_lossy(&log.lock().expect("lock")).to_string();
        let event = format!("{n} samples missing before sample {}", GAP_AT + n);
        let events = text.lines().filter(|l| l.contains(&event)).count();
        let c = change(&reference, &got, t_gap);
        let steps = rep.counters.as_ref().map_or(0, |c| c.clock_steps);
        println!(
            "drop of {n} samples at sample {GAP_AT}: reported {} samples (stats), {events} gap events \
             \"{event}\"; {} of {} pseudoranges after it ({} unmatched), largest change {:.3} m \
             ({:.4} samples); {} epochs after it, largest position change {:.3} sigma; clock steps \
             {steps} (reference {ref_steps})",
            s.source_gap_samples,
            c.pr,
            c.pr_expected,
            c.pr_unmatched,
            c.worst_pr_m,
            c.worst_pr_m / sample_m,
            c.epochs,
            c.worst_sigma,
        );
        assert_eq!(
            events,
            TOWERS.len(),
            "gap events {events}, expected one per cell, \"{event}\":\n{text}"
        );
        // Timing: every frame after the gap is there, with the pseudorange it has without the drop.
        assert!(
            c.pr + TOWERS.len() >= c.pr_expected && c.pr_unmatched == 0 && c.pr > 100,
            "drop {n}: {c:?}"
        );
        assert!(
            c.worst_pr_m < ALIGN_TOL_SAMPLES * sample_m,
            "drop {n}: a pseudorange moved {} m",
            c.worst_pr_m
        );
        // Position: no epoch after the gap further than 3 sigma from the run without the drop.
        assert!(c.epochs > 40, "drop {n}: {c:?}");
        assert!(
            c.worst_sigma < JUMP_SIGMA,
            "drop {n}: the position moved {} sigma",
            c.worst_sigma
        );
        assert_eq!(steps, ref_steps, "drop {n}: a clock step was seen");
    }
}
