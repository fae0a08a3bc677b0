//! Cells sharing an N_ID_2 close in delay: the fraction of pair cells found (right PCI, frame start
//! within 0.5 capture sample) against their delay separation and power difference, 25 PRB at
//! 7.68 Msps, 40 ms, per-RE SNR of the stronger cell 10 dB, a common carrier offset in +-20 kHz.
//! Run: `cargo bench --bench acquire_pairs` (CELLNAV_TRIALS=40 per point by default);
//! CELLNAV_SEPS="0.3,0.6" (us) and CELLNAV_DBS="0,3,6" (dB) select points; CELLNAV_SNR sets the
//! stronger cell's per-RE SNR; CELLNAV_DF_HZ the spread of their carrier offsets (+-100 Hz); CELLNAV_LIST_MISSES=1 prints each trial that missed a cell;
//! CELLNAV_SEED=<seed> runs that one trial (with CELLNAV_LOG=receiver=debug for its trace).
//! CELLNAV_FIGURE=1 draws docs/figures/acquire_pairs.svg: 0.02-1.5 us, 0 and 6 dB apart, the stronger
//! cell at 10, 0 and -4 dB per RE.
//! CELLNAV_CSV=<path> also writes each point's counts there (for bench/plot_acquisition.py), one row per
//! point: `snr_db,sep_us,diff_db,trials,cells,found,stronger,weaker,neither,wrong` (found counts cells of
//! `cells`; stronger, weaker and neither count trials; wrong counts reported PCIs not on the air).

#[path = "plot.rs"]
mod plot;

use std::io::Write as _;

use rand::{Rng, SeedableRng};
use receiver::acquire::{acquire, AcquireConfig};
use receiver::synth::{generate, CellSpec, SynthConfig};

const FS: f64 = 7.68e6;
const DURATION_MS: f64 = 40.0;
/// The frame timing a found cell must have: within this many capture samples of the truth.
const TIMING_TOL: f64 = 0.5;

#[derive(Default, Clone, Copy)]
struct Tally {
    cells: u32,
    found: u32,
    stronger: u32,
    weaker: u32,
    neither: u32,
    wrong: u32,
    trials: u32,
}

/// The spread of the two cells' carrier offsets, +- Hz (their eNodeBs' errors and Doppler).
fn cfo_spread_hz() -> f64 {
    std::env::var("CELLNAV_DF_HZ")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(100.0)
}

fn trial(sep_us: f64, diff_db: f64, snr_db: f64, seed: u64) -> Tally {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let n_id_2 = rng.gen_range(0..3u16);
    let a = rng.gen_range(0..168u16);
    let mut b = rng.gen_range(0..167u16);
    if b >= a {
        b += 1;
    }
    let cfo = rng.gen_range(-20e3..20e3);
    let base = rng.gen_range(0.0..200.0);
    let mut strong = CellSpec::new(3 * a + n_id_2, 25);
    strong.cfo = cfo;
    strong.delay = base;
    strong.sfn = rng.gen_range(0..1024);
    let mut weak = CellSpec::new(3 * b + n_id_2, 25);
    weak.cfo = cfo + cfo_spread_hz() * rng.gen_range(-1.0..1.0);
    weak.delay = base + sep_us * 1e-6 * FS;
    weak.power_db = -diff_db;
    weak.sfn = rng.gen_range(0..1024);
    let cfg = SynthConfig {
        sample_rate: Some(FS),
        duration_ms: DURATION_MS,
        snr_db: Some(snr_db),
        seed,
        center_frequency: Some(1.955e9),
        datetime: None,
        start_offset: rng.gen_range(0..76_800u64),
        datatype: Default::default(),
        carrier_phase: false,
        cells: vec![strong, weak],
    };
    let mut t = Tally {
        trials: 1,
        cells: 2,
        ..Tally::default()
    };
    let Ok((x, truth)) = generate(&cfg, "pair") else {
        return t;
    };
    let cells = acquire(&x, FS, &AcquireConfig::default()).unwrap_or_default();
    let frame = FS * 0.01;
    let mut hit = [false; 2];
    for c in &cells {
        let mut ok = false;
        for (i, tc) in truth.cells.iter().enumerate() {
            let d = (c.frame_start_sample - tc.frame_start_sample).rem_euclid(frame);
            if c.pci == tc.pci && d.min(frame - d) <= TIMING_TOL {
                hit[i] = true;
                ok = true;
            }
        }
        if !ok && !truth.cells.iter().any(|tc| tc.pci == c.pci) {
            t.wrong += 1;
        }
    }
    t.found = u32::from(hit[0]) + u32::from(hit[1]);
    t.stronger = u32::from(hit[0]);
    t.weaker = u32::from(hit[1]);
    t.neither = u32::from(!hit[0] && !hit[1]);
    if std::env::var_os("CELLNAV_LIST_MISSES").is_some() && t.found < 2 {
        let truth_s: Vec<_> = truth
            .cells
            .iter()
            .map(|c| (c.pci, c.frame_start_sample, c.cfo_hz))
            .collect();
        let found: Vec<_> = cells
            .iter()
            .map(|c| (c.pci, c.frame_start_sample, c.mib.is_some()))
            .collect();
        println!(
            "miss: seed {seed} sep {sep_us} us diff {diff_db} dB truth {truth_s:?} found {found:?}"
        );
    }
    t
}

fn add(a: Tally, b: Tally) -> Tally {
    Tally {
        cells: a.cells + b.cells,
        found: a.found + b.found,
        stronger: a.stronger + b.stronger,
        weaker: a.weaker + b.weaker,
        neither: a.neither + b.neither,
        wrong: a.wrong + b.wrong,
        trials: a.trials + b.trials,
    }
}

fn run_point(sep: f64, diff: f64, snr: f64, trials: u32, base_seed: u64) -> Tally {
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .max(1) as u32;
    std::thread::scope(|s| {
        let hs: Vec<_> = (0..threads)
            .map(|k| {
                s.spawn(move || {
                    let mut acc = Tally::default();
                    let mut i = k;
                    while i < trials {
                        acc = add(acc, trial(sep, diff, snr, base_seed + u64::from(i)));
                        i += threads;
                    }
                    acc
                })
            })
            .collect();
        hs.into_iter()
            .map(|h| h.join().unwrap_or_default())
            .fold(Tally::default(), add)
    })
}

fn list(var: &str, default: &[f64]) -> Vec<f64> {
    std::env::var(var).ok().map_or_else(
        || default.to_vec(),
        |v| v.split(',').filter_map(|s| s.trim().parse().ok()).collect(),
    )
}

/// The per-point CSV of CELLNAV_CSV, created before the run so that a bad path costs no trials.
fn csv_writer() -> Option<(String, std::io::BufWriter<std::fs::File>)> {
    let path = std::env::var("CELLNAV_CSV").ok()?;
    match std::fs::File::create(&path) {
        Ok(f) => Some((path, std::io::BufWriter::new(f))),
        Err(e) => {
            eprintln!("error: CELLNAV_CSV {path}: cannot create: {e}");
            std::process::exit(2);
        }
    }
}

/// Writes one CSV line; a failed write ends the run with exit 2 (a partial CSV would plot as data).
fn csv_line(csv: &mut Option<(String, std::io::BufWriter<std::fs::File>)>, line: &str) {
    if let Some((path, w)) = csv {
        if let Err(e) = writeln!(w, "{line}").and_then(|()| w.flush()) {
            eprintln!("error: CELLNAV_CSV {path}: cannot write: {e}");
            std::process::exit(2);
        }
    }
}

fn main() {
    let mut csv = csv_writer();
    csv_line(
        &mut csv,
        "snr_db,sep_us,diff_db,trials,cells,found,stronger,weaker,neither,wrong",
    );
    let trials: u32 = std::env::var("CELLNAV_TRIALS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(40);
    let snr: f64 = std::env::var("CELLNAV_SNR")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(10.0);
    if let Ok(filter) = tracing_subscriber::EnvFilter::try_from_env("CELLNAV_LOG") {
        tracing_subscriber::fmt().with_env_filter(filter).init();
    }
    let figure = std::env::var_os("CELLNAV_FIGURE").is_some();
    let seps = if figure {
        vec![0.02, 0.05, 0.1, 0.2, 0.3, 0.45, 0.6, 0.9, 1.2, 1.5]
    } else {
        list("CELLNAV_SEPS", &[0.3, 0.45, 0.6, 0.9, 1.2, 1.5])
    };
    let dbs = list("CELLNAV_DBS", &[0.0, 3.0, 6.0]);
    // The figure: where the pair test gives out, at lower SNRs of the stronger cell, 0 and 6 dB apart.
    let cases: Vec<(f64, f64)> = if figure {
        [10.0, 0.0, -4.0]
            .iter()
            .flat_map(|&s| [(s, 0.0), (s, 6.0)])
            .collect()
    } else {
        dbs.iter().map(|&d| (snr, d)).collect()
    };
    println!("pairs sharing N_ID_2: 25 PRB, 7.68 Msps, 40 ms, {trials} trials per point");
    println!(
        "{:>8} {:>8} {:>8} {:>10} {:>10} {:>10} {:>8} {:>6}",
        "snr_dB", "sep_us", "diff_dB", "found", "stronger", "weaker", "neither", "wrong"
    );
    let t0 = std::time::Instant::now();
    let colors = ["#1f77b4", "#d62728", "#2ca02c"];
    let mut curves: Vec<plot::Series> = Vec::new();
    for (k, &(snr, diff)) in cases.iter().enumerate() {
        let mut found = Vec::new();
        for &sep in &seps {
            let seed = 1_000_000 * (1 + (sep * 100.0).round() as u64) + 10_000 * diff as u64;
            let r = match std::env::var("CELLNAV_SEED")
                .ok()
                .and_then(|v| v.parse().ok())
            {
                Some(one) => trial(sep, diff, snr, one),
                None => run_point(sep, diff, snr, trials, seed),
            };
            let n = f64::from(r.trials.max(1));
            println!(
                "{snr:8.1} {sep:8.2} {diff:8.1} {:10.3} {:10.3} {:10.3} {:8} {:6}",
                f64::from(r.found) / f64::from(r.cells.max(1)),
                f64::from(r.stronger) / n,
                f64::from(r.weaker) / n,
                r.neither,
                r.wrong
            );
            csv_line(
                &mut csv,
                &format!(
                    "{snr},{sep},{diff},{},{},{},{},{},{},{}",
                    r.trials, r.cells, r.found, r.stronger, r.weaker, r.neither, r.wrong
                ),
            );
            found.push((sep, f64::from(r.found) / f64::from(r.cells.max(1))));
        }
        curves.push(plot::Series {
            name: if diff > 0.0 {
                format!("{snr} dB/RE, {diff} dB weaker")
            } else {
                format!("{snr} dB/RE, equal")
            },
            color: colors[(k / 2) % colors.len()],
            dashed: diff > 0.0,
            points_only: false,
            xy: found,
        });
    }
    if figure {
        let chart = plot::Chart {
            title: format!(
                "Two cells sharing N_ID_2, 25 PRB, 40 ms; legend: the stronger cell's SNR, the other's ({trials} trials)"
            ),
            x_label: "delay separation (us)".into(),
            y_label: "fraction of pair cells found (PCI, timing within 0.5 sample)".into(),
            x: (0.0, 1.6, 0.2),
            y: (0.0, 1.0, 0.2),
        };
        let out =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/figures/acquire_pairs.svg");
        match std::fs::write(&out, plot::svg(&chart, &curves)) {
            Ok(()) => println!("wrote {}", out.display()),
            Err(e) => println!("{}: {e}", out.display()),
        }
    }
    println!("elapsed {:.1} s", t0.elapsed().as_secs_f64());
}
