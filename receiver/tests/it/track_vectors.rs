//! Tracking and pseudoranges on captures nobody here made: the srsRAN two-cell vector (known relative
//! delay) and real over-the-air captures (code and carrier must agree).

use crate::common;

use receiver::acquire::{acquire, AcquireConfig};
use receiver::iq::read_capture;
use receiver::track::{track_in_memory, Epoch, TrackConfig};
use std::path::Path;

fn track_all(path: &Path) -> (f64, Option<f64>, Vec<Epoch>) {
    let (info, x) = read_capture(path).expect("capture reads");
    let cells = acquire(&x, info.sample_rate, &AcquireConfig::default()).expect("acquires");
    let t0 = info.datetime.unwrap_or_default();
    let epochs = track_in_memory(
        &x,
        info.sample_rate,
        info.center_frequency,
        t0,
        &cells,
        &TrackConfig::default(),
    )
    .expect("tracks");
    (info.sample_rate, info.center_frequency, epochs)
}

/// srsran_twocell_n25: PCI 250 is 555.25 samples (7.68 Msps) later than PCI 17, so
/// rho(250) - rho(17) = 555.25 * c / 7.68e6 = 21 674.45 m on every frame (same SFN).
#[test]
fn twocell_pseudorange_difference_within_a_metre() {
    let Some(shared) = common::shared() else {
        return;
    };
    let (_, _, epochs) = track_all(&shared.join("vectors/lte/srsran_twocell_n25.sigmf-meta"));
    let truth = 555.25 * 299_792_458.0 / 7.68e6;
    let mut errs = Vec::new();
    for a in epochs.iter().filter(|e| e.pci == 17) {
        if let Some(b) = epochs.iter().find(|e| e.pci == 250 && e.sfn == a.sfn) {
            errs.push(b.pseudorange_m - a.pseudorange_m - truth);
        }
    }
    println!("rho(250) - rho(17) - truth per frame, m: {errs:?}");
    assert!(errs.len() >= 3, "pairs: {errs:?}");
    let mean = errs.iter().sum::<f64>() / errs.len() as f64;
    let std = (errs.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / errs.len() as f64).sqrt();
    assert!(
        mean.abs() <= 1.0 && std <= 1.0,
        "errors {errs:?}: mean {mean}, std {std}"
    );
}

/// Real RTL-SDR capture, 62 ppm off: the pseudorange rate must equal the carrier's (code and carrier
/// share the receiver's crystal), to well under 1 ppm, and the cell stays locked.
#[test]
fn real_capture_code_rate_matches_carrier() {
    let Some(shared) = common::shared() else {
        return;
    };
    let (_, fc, epochs) =
        track_all(&shared.join("vectors/real/f796_s1.92_bw1.2_0.08s_rtlsdr.sigmf-meta"));
    let fc = fc.expect("centre frequency in the meta");
    let e: Vec<&Epoch> = epochs.iter().filter(|e| e.pci == 360).collect();
    assert!(e.len() >= 6, "{} epochs", e.len());
    assert!(e[1..].iter().all(|x| x.locked));
    let (a, b) = (e[1], e[e.len() - 1]);
    let dt = 0.01 * f64::from(b.sfn - a.sfn);
    let code_ppm = (b.pseudorange_m - a.pseudorange_m) / dt / 299_792_458.0 * 1e6;
    let carrier_ppm = -b.doppler_hz / fc * 1e6;
    assert!(
        (code_ppm - carrier_ppm).abs() < 1.0,
        "code {code_ppm} ppm, carrier {carrier_ppm} ppm"
    );
}
