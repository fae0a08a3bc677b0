//! Tracking in white noise (issue 4, 3b): per-frame pseudorange standard deviation against C/N0 for
//! 6, 25 and 100 PRB beside the Cramer-Rao bound of CRS timing (derived in docs/tracking.md).
//! Run: `cargo bench --bench track_noise` (prints the table; writes docs/figures/track_noise.svg).

use receiver::lte::numerology::CyclicPrefix;
use receiver::synth::config::OutputDatatype;
use receiver::synth::{generate, CellSpec, SynthConfig};
use receiver::time::Timestamp;
use receiver::track::{CellTracker, TrackCell, TrackConfig};
use std::fmt::Write as _;

const C: f64 = 299_792_458.0;
/// Per-RE SNRs, dB: from near the tracking threshold (summed pilot SNR 30) of 6 PRB up.
const SNRS_DB: [f64; 7] = [-10.0, -5.0, 0.0, 5.0, 10.0, 15.0, 20.0];
/// Frames per point: the standard deviation of 40 samples is known to ~11%.
const FRAMES: usize = 40;

/// Cramer-Rao sigma (m) of one frame's CRS timing, port 0, per-RE SNR `snr` (linear): pilots
/// 80 n_rb per frame, RMS frequency spread n_sc / sqrt(12) subcarriers, var = N^2 / (8 pi^2 SNR_tot
/// f_rms^2) samples^2 with N = fs / 15 kHz, so sigma in metres does not depend on fs.
fn crb_m(n_rb: u16, snr: f64) -> f64 {
    let pilots = 80.0 * f64::from(n_rb);
    let f_rms = 12.0 * f64::from(n_rb) / 12f64.sqrt();
    let n_over_fs = 1.0 / 15e3;
    n_over_fs * C / (8.0 * std::f64::consts::PI.powi(2) * pilots * snr * f_rms * f_rms).sqrt()
}

/// (C/N0 dB-Hz, measured sigma m, bound m, mean reported sigma_m) at one point.
fn point(n_rb: u16, snr_db: f64) -> Option<(f64, f64, f64, f64)> {
    let cell = CellSpec {
        pci: 42,
        n_rb,
        ports: 1,
        power_db: 0.0,
        delay: 17.3,
        cfo: 0.0,
        sfn: 0,
        doppler: 0.0,
        cp: CyclicPrefix::Normal,
        port_weights: None,
        taps: Vec::new(),
    };
    let cfg = SynthConfig {
        sample_rate: None,
        duration_ms: 10.0 * (FRAMES + 2) as f64,
        snr_db: Some(snr_db),
        seed: 5 + n_rb as u64,
        center_frequency: None,
        datetime: None,
        start_offset: 0,
        datatype: OutputDatatype::Cf32,
        carrier_phase: false,
        cells: vec![cell],
    };
    // A bench's fixture: the config above is valid by construction.
    let (x, truth) = generate(&cfg, "track-noise").expect("valid synth config");
    let fs = truth.sample_rate;
    let c = &truth.cells[0];
    let start = TrackCell {
        pci: c.pci,
        n_rb,
        ports: 1,
        cp: CyclicPrefix::Normal,
        frame_start_sample: c.frame_start_sample,
        sfn: c.sfn_at_frame_start,
        cfo_hz: 0.0,
    };
    let mut t = CellTracker::new(
        &TrackConfig::default(),
        &start,
        fs,
        None,
        Timestamp::default(),
    )
    .expect("valid tracker");
    let want = 17.3 / fs * C;
    let mut errs = Vec::new();
    let mut sig = Vec::new();
    while usize::try_from(t.needs().1).unwrap_or(usize::MAX) <= x.len() {
        if let (Some(e), _) = t.process_frame(&x, 0) {
            if e.locked {
                errs.push(e.pseudorange_m - want);
                sig.push(e.sigma_m);
            }
        }
    }
    if errs.len() < FRAMES / 2 {
        return None;
    }
    let mean = errs.iter().sum::<f64>() / errs.len() as f64;
    let sd =
        (errs.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / (errs.len() - 1) as f64).sqrt();
    let snr = 10f64.powf(snr_db / 10.0);
    let cn0 = snr_db + 10.0 * (12.0 * f64::from(n_rb) * 15e3).log10();
    Some((
        cn0,
        sd,
        crb_m(n_rb, snr),
        sig.iter().sum::<f64>() / sig.len() as f64,
    ))
}

fn main() {
    let mut series = Vec::new();
    println!(
        "{:>5} {:>7} {:>9} {:>11} {:>9} {:>7} {:>11}",
        "n_rb", "snr_dB", "C/N0", "sigma_m", "CRB_m", "ratio", "reported_m"
    );
    for n_rb in [6u16, 25, 100] {
        let mut pts = Vec::new();
        for snr_db in SNRS_DB {
            match point(n_rb, snr_db) {
                Some((cn0, sd, crb, rep)) => {
                    println!("{n_rb:>5} {snr_db:>7.1} {cn0:>9.1} {sd:>11.4} {crb:>9.4} {:>7.2} {rep:>11.4}", sd / crb);
                    pts.push((cn0, sd, crb));
                }
                None => println!("{n_rb:>5} {snr_db:>7.1}: not locked"),
            }
        }
        series.push((n_rb, pts));
    }
    let svg = plot(&series);
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/figures");
    let path = dir.join("track_noise.svg");
    match std::fs::create_dir_all(&dir).and_then(|_| std::fs::write(&path, svg)) {
        Ok(()) => println!("wrote {}", path.display()),
        Err(e) => println!("could not write {}: {e}", path.display()),
    }
}

/// One bandwidth's points: (N_RB, [(C/N0 dB-Hz, measured sigma m, bound m)]).
type Series = (u16, Vec<(f64, f64, f64)>);

/// Log-log plot: sigma (m) against C/N0 (dB-Hz); points measured, lines the bound.
fn plot(series: &[Series]) -> String {
    let (w, h) = (760.0, 520.0);
    let (px, py, pw, ph) = (80.0, 40.0, 640.0, 420.0);
    let (x0, x1) = (50.0, 110.0);
    let (l0, l1) = (-3.0f64, 2.0f64);
    let sx = |c: f64| px + (c - x0) / (x1 - x0) * pw;
    let sy = |m: f64| py + (l1 - m.max(1e-6).log10().clamp(l0, l1)) / (l1 - l0) * ph;
    let mut s = String::new();
    let _ = write!(s, "<svg xmlns='http://www.w3.org/2000/svg' width='{w}' height='{h}' font-family='sans-serif' font-size='12'>");
    let _ = write!(
        s,
        "<rect x='{px}' y='{py}' width='{pw}' height='{ph}' fill='none' stroke='black'/>"
    );
    let _ = write!(s, "<text x='{px}' y='25'>Per-frame pseudorange sigma (m, log) vs C/N0 (dB-Hz): dots measured, lines Cramer-Rao bound</text>");
    for e in -3..=2 {
        let y = sy(10f64.powi(e));
        let _ = write!(s, "<line x1='{px}' y1='{y}' x2='{}' y2='{y}' stroke='#ddd'/><text x='30' y='{}'>1e{e}</text>", px + pw, y + 4.0);
    }
    for c in (50..=110).step_by(10) {
        let x = sx(c as f64);
        let _ = write!(s, "<text x='{}' y='{}'>{c}</text>", x - 8.0, py + ph + 16.0);
    }
    let colours = ["#c00", "#080", "#00c"];
    for (i, (n_rb, pts)) in series.iter().enumerate() {
        let col = colours[i % 3];
        let line: Vec<String> = pts
            .iter()
            .map(|p| format!("{:.1},{:.1}", sx(p.0), sy(p.2)))
            .collect();
        let _ = write!(
            s,
            "<polyline points='{}' fill='none' stroke='{col}'/>",
            line.join(" ")
        );
        for p in pts {
            let _ = write!(
                s,
                "<circle cx='{:.1}' cy='{:.1}' r='3' fill='{col}'/>",
                sx(p.0),
                sy(p.1)
            );
        }
        let _ = write!(
            s,
            "<text x='{}' y='{}' fill='{col}'>{n_rb} PRB</text>",
            px + pw - 70.0,
            py + 20.0 + 16.0 * i as f64
        );
    }
    s.push_str("</svg>");
    s
}
