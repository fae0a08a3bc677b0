//! The live pipeline over loopback TCP: for each LTE rate (7.68 ... 30.72 Msps, sc16) a 4-cell
//! synthetic capture is played in a loop at real-time pace by a server thread, and the pipeline
//! (TCP source -> acquisition -> 4 trackers -> sink) runs on it with drops enabled. Prints, per rate,
//! the samples dropped after acquisition, the tracking throughput and the sample-in to row-out
//! latency (p50/p99/max; and over the steady state, after every tracker caught up with the backlog
//! queued while the first window was searched), then the highest rate sustained with no drop
//! (target: 30.72 Msps; latency target p99 <= 50 ms). Run: `cargo bench --bench pipeline_live`
//! (PIPELINE_LIVE_S: seconds per rate, default 6; PIPELINE_LIVE_RATES: comma-separated Msps to try,
//! default all four; PIPELINE_LIVE_START=1: the pipeline's live start, which skips the samples
//! queued during the first search instead of working them off).

use cellnav::pipeline::sink::Sink;
use cellnav::pipeline::{self, Config};
use navigator::navigate::NavEpoch;
use receiver::iq::{encode, Datatype};
use receiver::source::{connect, StreamInfo, TcpPolicy};
use receiver::time::Timestamp;
use receiver::track::Epoch;
use std::io::Write;
use std::net::TcpListener;
use std::process::Command;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Capture length played in a loop, ms: a whole number of 10 ms frames keeps the timing continuous.
const LOOP_MS: u32 = 400;
/// The four cells' PCIs: three share N_ID_2 = 2 (PCI mod 3), so the acquisition must tell them apart.
const PCIS: [u16; 4] = [11, 52, 173, 404];
/// Delay of the first cell and the step between cells, s (0.39 us and 0.91 us: 3 and 7 samples at
/// 7.68 Msps). Given in time, not samples, so that every rate plays the same scenario: delays of 3 + 7i
/// samples at every rate put the three N_ID_2 = 2 cells within 0.9 us of each other at 23.04 Msps (two
/// samples at the search's 1.92 Msps), where the acquisition finds one phantom cell and no MIB (the
/// 0 cells at 23.04 Msps, and the 1 and 2 at 15.36 and 30.72, of the earlier runs).
const DELAY_FIRST_S: f64 = 3.0 / 7.68e6;
const DELAY_STEP_S: f64 = 7.0 / 7.68e6;

struct Count {
    rows: Arc<AtomicU64>,
}

impl Sink for Count {
    fn pseudorange(&mut self, _e: &Epoch) -> cellnav::Result<()> {
        self.rows.fetch_add(1, Ordering::Relaxed);
        Ok(())
    }
    fn nav(&mut self, _e: &NavEpoch) -> cellnav::Result<()> {
        Ok(())
    }
    fn finish(&mut self) -> cellnav::Result<()> {
        Ok(())
    }
}

fn n_rb(fs: f64) -> u32 {
    match (fs / 1e6).round() as u32 {
        0..=8 => 25,
        9..=16 => 50,
        17..=24 => 75,
        _ => 100,
    }
}

/// A 4-cell capture at `fs` as sc16 bytes.
fn capture(dir: &std::path::Path, fs: f64) -> Vec<u8> {
    let name = dir.join(format!("cap{}", fs as u64));
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_cellnav"));
    cmd.args(["synth", "--out", &name.display().to_string()]);
    for (i, pci) in PCIS.iter().enumerate() {
        cmd.args([
            "--cell",
            &format!(
                "pci={pci},n_rb={},delay={},power_db={}",
                n_rb(fs),
                (DELAY_FIRST_S + DELAY_STEP_S * i as f64) * fs,
                -(i as f64) * 2.0
            ),
        ]);
    }
    cmd.args([
        "--rate",
        &fs.to_string(),
        "--snr-db",
        "15",
        "--freq",
        "1955e6",
    ]);
    cmd.args(["--duration-ms", &LOOP_MS.to_string(), "--seed", "9"]);
    let out = cmd.output().expect("synth runs");
    assert!(
        out.status.success(),
        "synth: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (_, x) = receiver::iq::read_capture(&name.with_extension("sigmf-meta")).expect("reads");
    let mut bytes = Vec::new();
    encode(Datatype::Ci16Le, &x, &mut bytes);
    bytes
}

struct Figures {
    dropped: u64,
    skipped: u64,
    rows: u64,
    p50: Option<f64>,
    p99: Option<f64>,
    max: Option<f64>,
    steady_p50: Option<f64>,
    steady_p99: Option<f64>,
    steady_max: Option<f64>,
    transient: Option<f64>,
    cells_locked: u64,
}

fn run_rate(dir: &std::path::Path, fs: f64, secs: f64, live_start: bool) -> Figures {
    let bytes = Arc::new(capture(dir, fs));
    let l = TcpListener::bind("127.0.0.1:0").expect("bind");
    let addr = l.local_addr().expect("addr");
    let total = (secs * fs) as u64;
    let server = std::thread::spawn({
        let bytes = bytes.clone();
        move || {
            let (mut s, _) = l.accept().expect("accept");
            let t0 = Instant::now();
            let block = 8192 * 4;
            let mut sent = 0u64;
            let mut off = 0usize;
            while sent < total {
                let due = Duration::from_secs_f64(sent as f64 / fs);
                if let Some(w) = due.checked_sub(t0.elapsed()) {
                    std::thread::sleep(w);
                }
                let end = (off + block).min(bytes.len());
                if s.write_all(&bytes[off..end]).is_err() {
                    return;
                }
                sent += ((end - off) / 4) as u64;
                off = if end == bytes.len() { 0 } else { end };
            }
        }
    });
    let info = StreamInfo {
        name: format!("tcp://{addr}"),
        sample_rate: fs,
        center_frequency: Some(1955e6),
        datatype: Datatype::Ci16Le,
        live: true,
    };
    let src = connect(
        &addr.to_string(),
        info,
        Some(Timestamp::new(1_796_126_400, 0.0)),
        &TcpPolicy::default(),
    )
    .expect("connects");
    let rows = Arc::new(AtomicU64::new(0));
    let cfg = Config {
        drop_when_behind: true,
        stats_every: None,
        live_start,
        ..Config::default()
    };
    let stop = Arc::new(AtomicBool::new(false));
    let rep = pipeline::run(
        Box::new(src),
        &cfg,
        Some(nav_setup(secs)),
        Box::new(Count { rows: rows.clone() }),
        stop,
    )
    .expect("pipeline runs");
    server.join().expect("server");
    let s = rep.stats;
    Figures {
        dropped: s.dropped_samples,
        skipped: s.skipped_samples,
        rows: rows.load(Ordering::Relaxed),
        p50: s.latency_p50_s,
        p99: s.latency_p99_s,
        max: s.latency_max_s,
        steady_p50: s.steady_latency_p50_s,
        steady_p99: s.steady_latency_p99_s,
        steady_max: s.steady_latency_max_s,
        transient: s.start_transient_s,
        cells_locked: s.cells,
    }
}

/// The EKF stage on GNSS fixes at 100 Hz paced by the UAV's tracking watermark (no base: the
/// latency of a position output is what the figure measures, not its accuracy).
fn nav_setup(secs: f64) -> pipeline::NavSetup {
    let model = navigator::model::FilterConfig::default()
        .validate()
        .expect("model");
    let towers = PCIS
        .iter()
        .enumerate()
        .map(|(i, &pci)| navigator::navigate::TowerPosition {
            pci,
            pos_m: [100.0 * i as f64, 500.0, 30.0],
        })
        .collect();
    let t0 = 1_796_126_400.0;
    let gnss = (0..(secs * 100.0) as usize)
        .map(|k| navigator::ekf::GnssFix {
            t_s: t0 + 0.01 * k as f64 - 0.001,
            pos_m: [0.0, 0.0, 30.0],
            sigma_h_m: 3.0,
            sigma_v_m: 5.0,
        })
        .collect();
    pipeline::NavSetup {
        navigator: navigator::online::OnlineNavigator::new(model, towers, [0.0; 3], 0.0, None),
        gnss,
        base: pipeline::BaseInput::Rows(Vec::new()),
    }
}

fn main() {
    let secs: f64 = std::env::var("PIPELINE_LIVE_S")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(6.0);
    let rates: Vec<f64> = std::env::var("PIPELINE_LIVE_RATES")
        .ok()
        .map(|s| {
            s.split(',')
                .filter_map(|r| r.trim().parse::<f64>().ok())
                .map(|r| r * 1e6)
                .collect()
        })
        .unwrap_or_else(|| vec![7.68e6, 15.36e6, 23.04e6, 30.72e6]);
    let live_start = std::env::var("PIPELINE_LIVE_START").is_ok_and(|v| v == "1");
    let dir = tempfile::tempdir().expect("tempdir");
    let mut best = None;
    println!(
        "pipeline_live: {secs} s per rate, 4 cells, sc16 over loopback TCP, 2-core machine{}",
        if live_start { ", live start" } else { "" }
    );
    for fs in rates {
        let f = run_rate(dir.path(), fs, secs, live_start);
        let ms = |v: Option<f64>| v.map_or("-".into(), |s| format!("{:.1}", s * 1e3));
        let expected_rows = (secs * 100.0 * 4.0) as u64;
        println!(
            "  {:>6.2} Msps: dropped {} samples ({:.2}% of {}), skipped {}, cells {}, rows {} of ~{}, latency p50 {} ms p99 {} ms max {} ms",
            fs * 1e-6,
            f.dropped,
            100.0 * f.dropped as f64 / (secs * fs),
            (secs * fs) as u64,
            f.skipped,
            f.cells_locked,
            f.rows,
            expected_rows,
            ms(f.p50),
            ms(f.p99),
            ms(f.max)
        );
        println!(
            "          steady state (after a start transient of {} ms): latency p50 {} ms p99 {} ms max {} ms",
            ms(f.transient),
            ms(f.steady_p50),
            ms(f.steady_p99),
            ms(f.steady_max)
        );
        if f.dropped == 0 && f.cells_locked == 4 {
            best = Some(fs);
        }
    }
    match best {
        Some(fs) => println!(
            "highest rate sustained without drops: {:.2} Msps (target 30.72)",
            fs * 1e-6
        ),
        None => println!("no rate sustained without drops (target 30.72 Msps)"),
    }
}
