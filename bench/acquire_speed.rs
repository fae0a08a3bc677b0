//! Acquisition speed (issue 3): CPU time of a blind search with MIB over a 40 ms capture at 7.68 Msps
//! (25 PRB) and 30.72 Msps (100 PRB), one thread. Target at 7.68 Msps: <= 4 ms of CPU per 40 ms.
//! Run: `cargo bench --bench acquire_speed` (CELLNAV_RUNS=15 by default); prints the median and the
//! minimum of the runs and the real-time factor. CELLNAV_ONLY=<text> keeps the cases whose label contains
//! it (e.g. `CELLNAV_ONLY="7.68 Msps 25 PRB, 1 cell" CELLNAV_RUNS=1` under
//! `valgrind --tool=callgrind --toggle-collect='receiver::acquire::acquire'` for instruction counts).
//! CELLNAV_SPEED_SNR=<dB> sets the per-RE SNR (default 0 dB); at -10 dB the early PSS search fails and
//! the full search runs after it, the weak-signal cost. CPU time: the thread's own clock
//! (`clock_gettime(CLOCK_THREAD_CPUTIME_ID)`, ns resolution); wall time where that is missing.

use receiver::acquire::{acquire, AcquireConfig};
use receiver::synth::{generate, CellSpec, SynthConfig};
use receiver::Complex32;
use std::time::Instant;

/// The 40 ms of the speed target: one BCH period.
const DURATION_MS: f64 = 40.0;

#[path = "thread_clock.rs"]
mod thread_clock;
use thread_clock::thread_cpu_ns;

fn capture(fs: f64, n_rb: u16, two_cells: bool, snr_db: f64) -> Vec<Complex32> {
    let mut a = CellSpec::new(17, n_rb);
    a.cfo = 4_321.0;
    a.sfn = 100;
    let mut cells = vec![a];
    if two_cells {
        let mut b = CellSpec::new(250, n_rb);
        b.cfo = 4_321.0;
        b.power_db = -3.0;
        b.delay = 555.25 * fs / 7.68e6;
        b.sfn = 7;
        cells.push(b);
    }
    let cfg = SynthConfig {
        sample_rate: Some(fs),
        duration_ms: DURATION_MS,
        snr_db: Some(snr_db),
        seed: 7,
        center_frequency: Some(1.955e9),
        datetime: None,
        start_offset: 12_345,
        datatype: Default::default(),
        carrier_phase: false,
        cells,
    };
    match generate(&cfg, "speed") {
        Ok((x, _)) => x,
        Err(e) => panic!("synthesis failed: {e}"),
    }
}

fn measure(label: &str, x: &[Complex32], fs: f64, runs: usize, want: usize) {
    let cfg = AcquireConfig::default();
    let mut cpu = Vec::with_capacity(runs);
    let mut wall = Vec::with_capacity(runs);
    let mut found = 0;
    for _ in 0..runs {
        let c0 = thread_cpu_ns();
        let t0 = Instant::now();
        let cells = acquire(x, fs, &cfg).unwrap_or_default();
        let w = t0.elapsed().as_secs_f64() * 1e3;
        wall.push(w);
        cpu.push(match (c0, thread_cpu_ns()) {
            (Some(a), Some(b)) => (b - a) as f64 * 1e-6,
            _ => w,
        });
        found = cells.iter().filter(|c| c.mib.is_some()).count();
    }
    cpu.sort_by(f64::total_cmp);
    wall.sort_by(f64::total_cmp);
    let med = cpu[cpu.len() / 2];
    println!(
        "{label:<34} cpu median {med:8.2} ms  min {:8.2} ms  wall median {:8.2} ms  {:6.1}x real time  cells with MIB {found}/{want}",
        cpu[0],
        wall[wall.len() / 2],
        DURATION_MS / med,
    );
}

fn main() {
    let runs: usize = std::env::var("CELLNAV_RUNS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(15)
        .max(1);
    if let Ok(filter) = tracing_subscriber::EnvFilter::try_from_env("CELLNAV_LOG") {
        tracing_subscriber::fmt().with_env_filter(filter).init();
    }
    let only = std::env::var("CELLNAV_ONLY").unwrap_or_default();
    let snr_db: f64 = std::env::var("CELLNAV_SPEED_SNR")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0.0);
    println!(
        "acquisition speed: 40 ms captures, {snr_db} dB per-RE SNR, {runs} runs each, one thread"
    );
    for (fs, n_rb) in [(1.92e6, 6u16), (7.68e6, 25), (30.72e6, 100)] {
        for two in [false, true] {
            let label = format!(
                "{:.2} Msps {n_rb} PRB, {} cell{}",
                fs / 1e6,
                1 + usize::from(two),
                if two { "s" } else { "" }
            );
            if !label.contains(only.as_str()) {
                continue;
            }
            let x = capture(fs, n_rb, two, snr_db);
            measure(&label, &x, fs, runs, 1 + usize::from(two));
        }
    }
}
