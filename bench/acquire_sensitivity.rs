//! Acquisition sensitivity (issue 3): probability of the right PCI and frame timing (+-1 sample), and
//! of a decoded MIB, against per-RE SNR for 40 ms captures at 25 PRB with a random carrier offset in
//! +-20 kHz, a random PCI and a random start; and the false-alarm rate on noise-only captures.
//! Run: `cargo bench --bench acquire_sensitivity` (CELLNAV_TRIALS=200 by default; prints a table and
//! writes target/acquire_sensitivity.svg). CELLNAV_SNRS="-12,-10,-8,-6" runs only those points (quick
//! mode; no plot). CELLNAV_LIST_MISSES=1 prints each trial that missed its cell, with what was found.
//! CELLNAV_MS=<ms> sets the capture length (default 40 ms), all of it searched; CELLNAV_NOISE_TRIALS
//! the number of noise-only captures (default: CELLNAV_TRIALS). CELLNAV_SEED=<snr>:<seed> runs that
//! one trial (with CELLNAV_LOG=receiver=debug for its trace). CELLNAV_FIGURE=1 draws
//! docs/figures/acquire_sensitivity.svg instead: 40 ms, 200 ms and 1 s captures (CELLNAV_TRIALS per
//! point, a quarter of them at 1 s).
//! CELLNAV_CSV=<path> also writes each point's counts there (for bench/plot_acquisition.py), one row per
//! point: `kind,capture_ms,snr_db,trials,found,mib,wrong_pci,timing_slips`; kind `signal` has the
//! columns of the table as counts of trials, kind `noise` (empty snr_db) counts in wrong_pci the
//! noise-only captures that gave a cell (no noise row when CELLNAV_NOISE_TRIALS=0).

use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use receiver::acquire::{acquire, AcquireConfig};
use receiver::synth::{generate, CellSpec, SynthConfig};
use receiver::Complex32;
use std::io::Write as _;
#[path = "plot.rs"]
mod plot;

const FS: f64 = 7.68e6;
/// Capture length unless CELLNAV_MS says otherwise, ms: one BCH period.
const DEFAULT_DURATION_MS: f64 = 40.0;

/// The capture length of every trial, ms (CELLNAV_MS); the acquisition searches all of it.
fn duration_ms() -> f64 {
    std::env::var("CELLNAV_MS")
        .ok()
        .and_then(|v| v.parse().ok())
        .filter(|&v: &f64| v.is_finite() && v >= 10.0)
        .unwrap_or(DEFAULT_DURATION_MS)
}

#[derive(Default, Clone, Copy)]
struct Tally {
    trials: u32,
    found: u32,
    mib: u32,
    /// Cells reported whose PCI is not on the air (noise only: any cell).
    false_cells: u32,
    /// The cell on the air reported with its frame timing more than 1 sample off.
    slips: u32,
}

fn trial(snr_db: Option<f64>, seed: u64, ms: f64) -> Tally {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let cfg_acq = AcquireConfig {
        max_window_ms: ms,
        ..AcquireConfig::default()
    };
    let mut t = Tally {
        trials: 1,
        ..Tally::default()
    };
    let Some(snr) = snr_db else {
        let n = (FS * ms * 1e-3) as usize;
        let x: Vec<Complex32> = (0..n)
            .map(|_| {
                Complex32::new(
                    rng.sample::<f32, _>(StandardNormal),
                    rng.sample::<f32, _>(StandardNormal),
                )
            })
            .collect();
        let cells = acquire(&x, FS, &cfg_acq).unwrap_or_default();
        t.false_cells = u32::from(!cells.is_empty());
        return t;
    };
    let pci = rng.gen_range(0..504u16);
    let mut cell = CellSpec::new(pci, 25);
    cell.cfo = rng.gen_range(-20e3..20e3);
    cell.sfn = rng.gen_range(0..1024u16);
    let cfg = SynthConfig {
        sample_rate: Some(FS),
        duration_ms: ms,
        snr_db: Some(snr),
        seed,
        center_frequency: Some(1.955e9),
        datetime: None,
        start_offset: rng.gen_range(0..76_800u64),
        datatype: Default::default(),
        carrier_phase: false,
        cells: vec![cell],
    };
    let Ok((x, truth)) = generate(&cfg, "trial") else {
        return t;
    };
    let Ok(cells) = acquire(&x, FS, &cfg_acq) else {
        return t;
    };
    let tc = &truth.cells[0];
    let frame = FS * 0.01;
    for c in &cells {
        let d = (c.frame_start_sample - tc.frame_start_sample).rem_euclid(frame);
        let ok = c.pci == tc.pci && d.min(frame - d) <= 1.0;
        if c.pci == tc.pci && std::env::var_os("CELLNAV_LIST_TIMING").is_some() {
            let e = if d > frame / 2.0 { d - frame } else { d };
            println!("timing: seed {seed} snr {snr} error {e:.3} samples");
        }
        if c.pci == tc.pci && !ok {
            t.slips += 1;
        }
        if ok {
            t.found = 1;
            if c.mib.as_ref().is_some_and(|m| m.n_rb == 25 && m.ports == 1) {
                t.mib = 1;
            }
        } else if c.pci != tc.pci {
            t.false_cells += 1;
        }
    }
    if std::env::var_os("CELLNAV_LIST_MISSES").is_some() && t.found == 0 {
        println!(
            "miss: seed {seed} snr {snr} pci {pci} start {} cfo {} cells {cells:?}",
            tc.frame_start_sample, cfg.cells[0].cfo
        );
    }
    t
}

fn run_point(snr: Option<f64>, trials: u32, base_seed: u64, ms: f64) -> Tally {
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .max(1) as u32;
    let sums: Vec<Tally> = std::thread::scope(|s| {
        let hs: Vec<_> = (0..threads)
            .map(|k| {
                s.spawn(move || {
                    let mut acc = Tally::default();
                    let mut i = k;
                    while i < trials {
                        let r = trial(snr, base_seed + u64::from(i), ms);
                        acc.trials += r.trials;
                        acc.found += r.found;
                        acc.mib += r.mib;
                        acc.false_cells += r.false_cells;
                        acc.slips += r.slips;
                        i += threads;
                    }
                    acc
                })
            })
            .collect();
        hs.into_iter()
            .map(|h| h.join().unwrap_or_default())
            .collect()
    });
    sums.iter().fold(Tally::default(), |a, b| Tally {
        trials: a.trials + b.trials,
        found: a.found + b.found,
        mib: a.mib + b.mib,
        false_cells: a.false_cells + b.false_cells,
        slips: a.slips + b.slips,
    })
}

/// The per-point CSV of CELLNAV_CSV, created before the run so that a bad path costs no trials.
struct Csv(Option<(String, std::io::BufWriter<std::fs::File>)>);

impl Csv {
    fn from_env() -> Self {
        let Ok(path) = std::env::var("CELLNAV_CSV") else {
            return Self(None);
        };
        match std::fs::File::create(&path) {
            Ok(f) => {
                let mut csv = Self(Some((path, std::io::BufWriter::new(f))));
                csv.line("kind,capture_ms,snr_db,trials,found,mib,wrong_pci,timing_slips");
                csv
            }
            Err(e) => {
                eprintln!("error: CELLNAV_CSV {path}: cannot create: {e}");
                std::process::exit(2);
            }
        }
    }

    /// One point's counts; `snr` None is the noise-only point.
    fn point(&mut self, ms: f64, snr: Option<f64>, r: &Tally) {
        let (kind, snr) = snr.map_or(("noise", String::new()), |s| ("signal", s.to_string()));
        self.line(&format!(
            "{kind},{ms},{snr},{},{},{},{},{}",
            r.trials, r.found, r.mib, r.false_cells, r.slips
        ));
    }

    /// A failed write ends the run with exit 2: a partial CSV would plot as data.
    fn line(&mut self, line: &str) {
        if let Some((path, w)) = &mut self.0 {
            if let Err(e) = writeln!(w, "{line}").and_then(|()| w.flush()) {
                eprintln!("error: CELLNAV_CSV {path}: cannot write: {e}");
                std::process::exit(2);
            }
        }
    }
}

fn main() {
    if let Ok(filter) = tracing_subscriber::EnvFilter::try_from_env("CELLNAV_LOG") {
        tracing_subscriber::fmt().with_env_filter(filter).init();
    }
    if let Some((snr, seed)) = std::env::var("CELLNAV_SEED").ok().and_then(|v| {
        let (a, b) = v.split_once(':')?;
        Some((a.parse::<f64>().ok()?, b.parse::<u64>().ok()?))
    }) {
        let t = trial(Some(snr), seed, duration_ms());
        println!(
            "seed {seed} at {snr} dB: found {} MIB {} wrong PCI {} timing slips {}",
            t.found, t.mib, t.false_cells, t.slips
        );
        return;
    }
    let trials: u32 = std::env::var("CELLNAV_TRIALS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(200);
    let mut csv = Csv::from_env();
    if std::env::var_os("CELLNAV_FIGURE").is_some() {
        figure(trials, &mut csv);
        return;
    }
    let quick: Option<Vec<f64>> = std::env::var("CELLNAV_SNRS")
        .ok()
        .map(|v| v.split(',').filter_map(|s| s.trim().parse().ok()).collect());
    let snrs: Vec<f64> = quick
        .clone()
        .unwrap_or_else(|| (0..=8).map(|i| -16.0 + 2.0 * f64::from(i)).collect());
    println!(
        "acquisition sensitivity: 25 PRB, {} ms, CFO uniform +-20 kHz, {trials} trials per point",
        duration_ms()
    );
    println!(
        "{:>8} {:>12} {:>10} {:>10} {:>13}",
        "SNR_dB", "P(PCI+time)", "P(MIB)", "wrong PCI", "timing slips"
    );
    let mut rows = Vec::new();
    let t0 = std::time::Instant::now();
    for &snr in &snrs {
        let r = run_point(Some(snr), trials, seed_of(snr), duration_ms());
        let pf = f64::from(r.found) / f64::from(r.trials.max(1));
        let pm = f64::from(r.mib) / f64::from(r.trials.max(1));
        println!(
            "{snr:8.1} {pf:12.3} {pm:10.3} {:10} {:13}",
            r.false_cells, r.slips
        );
        csv.point(duration_ms(), Some(snr), &r);
        rows.push((snr, pf, pm));
    }
    let noise_trials: u32 = std::env::var("CELLNAV_NOISE_TRIALS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(trials);
    let fa = run_point(None, noise_trials, 99_000_000, duration_ms());
    if noise_trials > 0 {
        csv.point(duration_ms(), None, &fa);
    }
    println!(
        "noise only: {} of {} captures gave a cell (false-alarm rate {:.3})",
        fa.false_cells,
        fa.trials,
        f64::from(fa.false_cells) / f64::from(fa.trials.max(1))
    );
    println!("elapsed {:.1} s", t0.elapsed().as_secs_f64());
    if quick.is_some() {
        return;
    }
    // The plain run's own picture (one duration); `CELLNAV_FIGURE=1` draws the docs' figure instead.
    let chart = plot::Chart {
        title: format!(
            "Acquisition, 25 PRB, {} ms, {trials} trials per point",
            duration_ms()
        ),
        x_label: "per-RE SNR (dB)".into(),
        y_label: "fraction of trials".into(),
        x: (-16.0, 0.0, 2.0),
        y: (0.0, 1.0, 0.2),
    };
    let series = vec![
        series(
            "PCI and timing",
            "#1f77b4",
            false,
            rows.iter().map(|r| (r.0, r.1)),
        ),
        series("MIB", "#1f77b4", true, rows.iter().map(|r| (r.0, r.2))),
    ];
    let out =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("target/acquire_sensitivity.svg");
    if std::fs::write(&out, plot::svg(&chart, &series)).is_ok() {
        println!("wrote {}", out.display());
    }
}

/// The seeds follow the SNR, not its position, so that a quick run repeats the full one's trials.
fn seed_of(snr: f64) -> u64 {
    let point = ((snr + 16.0) / 2.0).round().max(0.0) as u64;
    1_000_000 * (point + 1)
}

fn series(
    name: &str,
    color: &'static str,
    dashed: bool,
    xy: impl Iterator<Item = (f64, f64)>,
) -> plot::Series {
    plot::Series {
        name: name.into(),
        color,
        dashed,
        points_only: false,
        xy: xy.collect(),
    }
}

/// docs/figures/acquire_sensitivity.svg: found and MIB against SNR from 40 ms, found from 200 ms and 1 s.
fn figure(trials: u32, csv: &mut Csv) {
    let mut all = Vec::new();
    for (ms, snrs, color, mib) in [
        (
            40.0,
            (-8..=0).map(|i| 2.0 * f64::from(i)).collect::<Vec<_>>(),
            "#1f77b4",
            true,
        ),
        (
            200.0,
            (-10..=-6).map(|i| 2.0 * f64::from(i)).collect(),
            "#d62728",
            false,
        ),
        (1000.0, vec![-22.0, -20.0, -18.0], "#2ca02c", false),
    ] {
        let n = if ms > 500.0 {
            (trials / 4).max(10)
        } else {
            trials
        };
        let rows: Vec<(f64, Tally)> = snrs
            .iter()
            .map(|&snr| (snr, run_point(Some(snr), n, seed_of(snr), ms)))
            .collect();
        for (snr, r) in &rows {
            csv.point(ms, Some(*snr), r);
            println!(
                "{ms:6} ms {snr:6.1} dB: found {:.3} MIB {:.3} wrong PCI {} slips {} ({} trials)",
                f64::from(r.found) / f64::from(r.trials.max(1)),
                f64::from(r.mib) / f64::from(r.trials.max(1)),
                r.false_cells,
                r.slips,
                r.trials
            );
        }
        let frac = |v: u32, r: &Tally| f64::from(v) / f64::from(r.trials.max(1));
        all.push(series(
            &format!("found, {ms} ms"),
            color,
            false,
            rows.iter().map(|(s, r)| (*s, frac(r.found, r))),
        ));
        if mib {
            all.push(series(
                &format!("MIB, {ms} ms"),
                color,
                true,
                rows.iter().map(|(s, r)| (*s, frac(r.mib, r))),
            ));
        }
    }
    let chart = plot::Chart {
        title: format!(
            "Blind acquisition, 25 PRB, 7.68 Msps, CFO +-20 kHz: PCI and timing (1 sample), MIB ({trials} trials; 1 s: {})",
            (trials / 4).max(10)
        ),
        x_label: "per-RE SNR (dB)".into(),
        y_label: "fraction of trials".into(),
        x: (-22.0, 0.0, 2.0),
        y: (0.0, 1.0, 0.2),
    };
    let out = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("docs/figures/acquire_sensitivity.svg");
    match std::fs::write(&out, plot::svg(&chart, &all)) {
        Ok(()) => println!("wrote {}", out.display()),
        Err(e) => println!("{}: {e}", out.display()),
    }
}
