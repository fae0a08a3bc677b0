//! The receiver's own multipath bias (`track::bias::multipath_bias_m`, the function `calibrate` and the
//! replay use) against the bias that tracking measures on synthesised I/Q through the same channel.

use crate::track_common;

use receiver::synth::TapSpec;
use receiver::track::bias::{multipath_bias_m, Discriminator, Tap};
use receiver::track::TrackConfig;
use track_common::{cell, config, start_from_truth, synth, track_frames};

const C: f64 = 299_792_458.0;

/// Mean pseudorange (m) over the frames after the first of a noise-free capture of one cell of
/// `n_rb` behind `taps` (excess m, amplitude, phase deg); the first frame is left out because the DLL
/// starts half a sample off.
fn tracked_mean_pr(n_rb: u16, taps: &[(f64, f64, f64)]) -> f64 {
    let mut c = cell(1, n_rb, 10.25);
    c.taps = taps
        .iter()
        .map(|&(m, a, ph)| TapSpec {
            delay_ns: m / C * 1e9,
            gain_db: 20.0 * a.log10(),
            phase_deg: ph,
        })
        .collect();
    let cfg = config(vec![c], 50.0, None, None);
    let (x, truth) = synth(&cfg);
    let start = start_from_truth(&truth, 0, 0.4, 0.0);
    let frames = track_frames(&x, truth.sample_rate, None, &start, &TrackConfig::default());
    let prs: Vec<f64> = frames
        .iter()
        .skip(1)
        .map(|e| {
            e.as_ref()
                .expect("a clean cell is measured every frame")
                .pseudorange_m
        })
        .collect();
    assert!(prs.len() >= 3, "{} frames", prs.len());
    prs.iter().sum::<f64>() / prs.len() as f64
}

/// Agreement bound: the library's bias is the same estimator on the same pilots (noise-free), so the
/// two differ only by the tracker's window and DLL placement (the golden-section search starts from a
/// different grid), f32 arithmetic, and the tracker averaging the pilots of both CRS symbol pairs;
/// 0.25 m plus 5% of the bias covers these and is still a tenth of a sample at 20 MHz.
const AGREEMENT_ABS_M: f64 = 0.25;
const AGREEMENT_REL: f64 = 0.05;

#[test]
fn bias_function_matches_tracked_synthetic_iq() {
    let channels: [(f64, f64, f64); 3] = [(45.0, 0.5, 0.0), (90.0, 0.8, 180.0), (150.0, 0.5, 90.0)];
    let mut rows = Vec::new();
    for n_rb in [6u16, 15, 25, 100] {
        let clean = tracked_mean_pr(n_rb, &[]);
        for &(m, a, ph) in &channels {
            let tracked = tracked_mean_pr(n_rb, &[(m, a, ph)]) - clean;
            let lib = multipath_bias_m(
                &[Tap::from_excess(m, a, ph.to_radians())],
                n_rb,
                Discriminator::FirstPath,
            )
            .expect("standard bandwidth");
            println!("n_rb {n_rb:3} tau {m:5.1} m a {a} phase {ph:5.1}: tracked {tracked:8.3} m, library {lib:8.3} m");
            rows.push((n_rb, m, a, ph, tracked, lib));
        }
    }
    for (n_rb, m, a, ph, tracked, lib) in rows {
        assert!(
            (tracked - lib).abs() <= AGREEMENT_ABS_M + AGREEMENT_REL * lib.abs(),
            "n_rb {n_rb} tau {m} m a {a} phase {ph}: tracked {tracked} m vs library {lib} m"
        );
    }
}
