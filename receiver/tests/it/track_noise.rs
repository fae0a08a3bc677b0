//! Tracking in white noise (issue 4, 3b): the per-frame pseudorange standard deviation stays within
//! 2x of the Cramer-Rao bound of CRS timing above the tracking threshold (docs/tracking.md derives
//! the bound; `cargo bench --bench track_noise` draws the whole curve).

use crate::track_common;

use receiver::track::TrackConfig;
use track_common::{cell, config, start_from_truth, synth, track_frames};

const C: f64 = 299_792_458.0;

/// The bound of docs/tracking.md for one port: 80 n_rb pilots per frame, f_rms = n_sc / sqrt(12).
fn crb_m(n_rb: u16, snr_db: f64) -> f64 {
    let snr_total = 80.0 * f64::from(n_rb) * 10f64.powf(snr_db / 10.0);
    let f_rms = 12.0 * f64::from(n_rb) / 12f64.sqrt();
    C / 15e3 / (8.0 * std::f64::consts::PI.powi(2) * snr_total * f_rms * f_rms).sqrt()
}

fn frame_sigma_m(n_rb: u16, snr_db: f64) -> f64 {
    let cfg = config(vec![cell(9, n_rb, 12.6)], 320.0, Some(snr_db), None);
    let (x, truth) = synth(&cfg);
    let fs = truth.sample_rate;
    let start = start_from_truth(&truth, 0, 0.0, 0.0);
    let want = 12.6 / fs * C;
    let errs: Vec<f64> = track_frames(&x, fs, None, &start, &TrackConfig::default())
        .into_iter()
        .flatten()
        .filter(|e| e.locked)
        .map(|e| e.pseudorange_m - want)
        .collect();
    assert!(errs.len() >= 25, "{} locked frames", errs.len());
    let m = errs.iter().sum::<f64>() / errs.len() as f64;
    (errs.iter().map(|e| (e - m).powi(2)).sum::<f64>() / (errs.len() - 1) as f64).sqrt()
}

#[test]
fn per_frame_sigma_within_twice_the_cramer_rao_bound() {
    for (n_rb, snr_db) in [(6u16, 0.0), (25, -5.0), (25, 10.0)] {
        let sd = frame_sigma_m(n_rb, snr_db);
        let crb = crb_m(n_rb, snr_db);
        println!("{n_rb} PRB at {snr_db} dB per RE: sigma {sd:.3} m, bound {crb:.3} m");
        assert!(
            sd <= 2.0 * crb,
            "{n_rb} PRB {snr_db} dB: {sd} m vs bound {crb} m"
        );
    }
}
