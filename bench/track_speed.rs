//! Tracking speed (issue 4, item 4): 4 cells at 20 MHz (30.72 Msps) on one core and on two threads,
//! and 1 cell at 3 MHz (3.84 Msps), as multiples of real time. Targets: >= 5x and >= 100x.
//! Run: `cargo bench --bench track_speed` (prints the real-time factors, then criterion's timings;
//! `cargo bench --bench track_speed zzz` prints the factors only). "One core" tracks cell after cell
//! through the whole capture; "cells in time order" serves them frame by frame as `cellnav track` does.
//! Profile: `TRACK_SPEED_PROFILE=1 valgrind --tool=callgrind --toggle-collect='*CellTracker::process_frame*'
//! <bench binary>` runs each configuration once on one core and prints the cell-frames processed (the
//! instruction count per cell-frame is callgrind's total over that).

use criterion::{criterion_group, criterion_main, Criterion};
use num_complex::Complex32;
use receiver::lte::numerology::CyclicPrefix;
use receiver::synth::config::OutputDatatype;
use receiver::synth::{generate, CellSpec, SynthConfig, Truth};
use receiver::time::Timestamp;
use receiver::track::{CellTracker, TrackCell, TrackConfig};
use std::time::Instant;

/// Capture length, ms: 20 frames per cell, enough to amortise the trackers' set-up.
const CAPTURE_MS: f64 = 200.0;

fn capture(n_rb: u16, pcis: &[u16]) -> (Vec<Complex32>, Truth) {
    let cells = pcis
        .iter()
        .enumerate()
        .map(|(i, &pci)| CellSpec {
            pci,
            n_rb,
            ports: 2,
            power_db: -3.0 * i as f64,
            delay: 13.7 + 41.3 * i as f64,
            cfo: 150.0,
            sfn: 100,
            doppler: 0.0,
            cp: CyclicPrefix::Normal,
            port_weights: None,
            taps: Vec::new(),
        })
        .collect();
    let cfg = SynthConfig {
        sample_rate: None,
        duration_ms: CAPTURE_MS,
        snr_db: Some(10.0),
        seed: 3,
        center_frequency: Some(1.8e9),
        datetime: None,
        start_offset: 0,
        datatype: OutputDatatype::Cf32,
        carrier_phase: false,
        cells,
    };
    // A bench's fixture: the config above is valid by construction.
    generate(&cfg, "track-speed").expect("valid synth config")
}

fn starts(truth: &Truth) -> Vec<TrackCell> {
    truth
        .cells
        .iter()
        .map(|c| TrackCell {
            pci: c.pci,
            n_rb: c.n_rb,
            ports: c.ports,
            cp: CyclicPrefix::Normal,
            frame_start_sample: c.frame_start_sample + 0.3,
            sfn: c.sfn_at_frame_start,
            cfo_hz: 150.0,
        })
        .collect()
}

/// Tracks `cells` through `x`; the number of epochs.
fn track(x: &[Complex32], fs: f64, cells: &[TrackCell]) -> usize {
    track_counting(x, fs, cells).0
}

/// Tracks `cells` through `x`; the number of epochs and of cell-frames processed.
fn track_counting(x: &[Complex32], fs: f64, cells: &[TrackCell]) -> (usize, usize) {
    let cfg = TrackConfig::default();
    let (mut n, mut frames) = (0, 0);
    for c in cells {
        let mut t = CellTracker::new(&cfg, c, fs, Some(1.8e9), Timestamp::default())
            .expect("valid tracker");
        while usize::try_from(t.needs().1).unwrap_or(usize::MAX) <= x.len() {
            n += usize::from(t.process_frame(x, 0).0.is_some());
            frames += 1;
        }
    }
    (n, frames)
}

/// The same with the cells served in time order, the tracker whose next frame starts earliest first
/// (as `cellnav track` and the pipeline do): the cells then read the same 10 ms of samples one after
/// another, from cache, where cell after cell streams the whole capture from memory once per cell.
fn track_interleaved(x: &[Complex32], fs: f64, cells: &[TrackCell]) -> usize {
    let cfg = TrackConfig::default();
    let mut trackers: Vec<CellTracker> = cells
        .iter()
        .map(|c| {
            CellTracker::new(&cfg, c, fs, Some(1.8e9), Timestamp::default()).expect("valid tracker")
        })
        .collect();
    let mut n = 0;
    while let Some(t) = trackers
        .iter_mut()
        .filter(|t| usize::try_from(t.needs().1).unwrap_or(usize::MAX) <= x.len())
        .min_by_key(|t| t.needs().0)
    {
        n += usize::from(t.process_frame(x, 0).0.is_some());
    }
    n
}

/// The same on two threads, cells split between them.
fn track_two_threads(x: &[Complex32], fs: f64, cells: &[TrackCell]) -> usize {
    let (a, b) = cells.split_at(cells.len() / 2);
    std::thread::scope(|s| {
        let h = s.spawn(|| track(x, fs, a));
        let nb = track(x, fs, b);
        h.join().expect("tracking thread") + nb
    })
}

/// CPU time the calling thread has used, s (Linux: /proc/thread-self/schedstat's run time, ns; NaN
/// elsewhere). On a loaded machine it is what one core's speed is judged by: wall time counts the
/// waiting for the others' work.
fn thread_cpu_s() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<u64>().ok())
        .map_or(f64::NAN, |ns| ns as f64 * 1e-9)
}

/// Runs `f` 3 times; prints the wall-clock real-time factor and, for work on the calling thread only
/// (`one_thread`), the factor by its CPU time.
fn realtime(label: &str, x: &[Complex32], fs: f64, one_thread: bool, f: impl Fn() -> usize) {
    let runs = 3;
    let cpu0 = thread_cpu_s();
    let t = Instant::now();
    let mut epochs = 0;
    for _ in 0..runs {
        epochs = f();
    }
    let per_run = t.elapsed().as_secs_f64() / runs as f64;
    let capture_s = x.len() as f64 / fs;
    let mut line = format!(
        "{label}: {epochs} epochs, {per_run:.3} s wall per run, {:.1}x real time",
        capture_s / per_run
    );
    if one_thread {
        let cpu = (thread_cpu_s() - cpu0) / runs as f64;
        line += &format!(
            "; {cpu:.3} s CPU per run, {:.1}x real time by CPU time",
            capture_s / cpu
        );
    }
    println!("{line}");
}

fn bench(c: &mut Criterion) {
    let (x20, t20) = capture(100, &[11, 57, 202, 403]);
    let cells20 = starts(&t20);
    let fs20 = t20.sample_rate;
    let (x3, t3) = capture(15, &[88]);
    let cells3 = starts(&t3);
    let fs3 = t3.sample_rate;
    if std::env::var_os("TRACK_SPEED_PROFILE").is_some() {
        let (e20, f20) = track_counting(&x20, fs20, &cells20);
        println!("profile: 4 cells, 20 MHz: {e20} epochs, {f20} cell-frames");
        let (e3, f3) = track_counting(&x3, fs3, &cells3);
        println!("profile: 1 cell, 3 MHz: {e3} epochs, {f3} cell-frames");
        return;
    }
    realtime(
        "4 cells, 20 MHz (30.72 Msps), one core",
        &x20,
        fs20,
        true,
        || track(&x20, fs20, &cells20),
    );
    realtime(
        "4 cells, 20 MHz (30.72 Msps), one core, cells in time order",
        &x20,
        fs20,
        true,
        || track_interleaved(&x20, fs20, &cells20),
    );
    realtime(
        "4 cells, 20 MHz (30.72 Msps), two threads",
        &x20,
        fs20,
        false,
        || track_two_threads(&x20, fs20, &cells20),
    );
    realtime(
        "1 cell, 3 MHz (3.84 Msps), one core",
        &x3,
        fs3,
        true,
        || track(&x3, fs3, &cells3),
    );
    let mut g = c.benchmark_group("track_speed");
    g.sample_size(10);
    g.bench_function("4 cells 100 PRB 200 ms, one core", |b| {
        b.iter(|| track(&x20, fs20, &cells20))
    });
    g.bench_function("1 cell 15 PRB 200 ms, one core", |b| {
        b.iter(|| track(&x3, fs3, &cells3))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
