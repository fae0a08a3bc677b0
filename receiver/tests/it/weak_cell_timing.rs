//! The frame timing of a weak cell acquired from a long capture (issue 23: 25 PRB at -16 dB per RE
//! from 200 ms): the CRS delay estimate must combine a group's pilots coherently once the carrier
//! offset is known. Non-coherent across CRS symbols (12 pilots each, per-symbol SNR 0.3) its error
//! was 0.39 sample rms at 7.68 Msps, and one cell in 50 was reported more than 1 sample off; the
//! Cramer-Rao bound of the central 6 RB's pilots over 200 ms is about 0.18 sample.

use receiver::acquire::{acquire, AcquireConfig};
use receiver::synth::{generate, CellSpec, SynthConfig};

const FS: f64 = 7.68e6;
const TRIALS: u64 = 32;
/// Largest rms timing error over the trials, samples at 7.68 Msps: the coherent estimate measured
/// 0.19 over 100 trials, the non-coherent one 0.39; 0.25 separates them by more than two standard
/// deviations of a 32-trial rms either way.
const MAX_RMS_SAMPLES: f64 = 0.25;

/// Timing error of the true cell in trial `k` (None: not found).
fn trial(k: u64) -> Option<f64> {
    // A fixed spread of PCIs, offsets within +-20 kHz and frame positions (no RNG needed).
    let pci = ((k * 157 + 11) % 504) as u16;
    let mut cell = CellSpec::new(pci, 25);
    cell.cfo = -19_000.0 + 38_000.0 * ((k * 37) % TRIALS) as f64 / TRIALS as f64;
    cell.sfn = (k * 101 % 1024) as u16;
    let cfg = SynthConfig {
        sample_rate: Some(FS),
        duration_ms: 200.0,
        snr_db: Some(-16.0),
        seed: 7_000 + k,
        center_frequency: Some(1.955e9),
        datetime: None,
        start_offset: (k * 12_345) % 76_800,
        datatype: Default::default(),
        carrier_phase: false,
        cells: vec![cell],
    };
    let (x, truth) = generate(&cfg, "weak").expect("synthesis");
    let found = acquire(&x, FS, &AcquireConfig::default()).expect("acquisition runs");
    let t = &truth.cells[0];
    assert!(
        found.iter().all(|c| c.pci == t.pci),
        "trial {k}: a PCI not on the air: {found:?}"
    );
    let frame = FS * 0.01;
    found.iter().find(|c| c.pci == t.pci).map(|c| {
        let d = (c.frame_start_sample - t.frame_start_sample).rem_euclid(frame);
        if d > frame / 2.0 {
            d - frame
        } else {
            d
        }
    })
}

#[test]
fn a_weak_cells_frame_timing_combines_its_pilots_coherently() {
    let errors: Vec<Option<f64>> = std::thread::scope(|s| {
        let hs: Vec<_> = (0..2u64)
            .map(|h| {
                s.spawn(move || {
                    (0..TRIALS)
                        .filter(|k| k % 2 == h)
                        .map(|k| (k, trial(k)))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        let mut all: Vec<(u64, Option<f64>)> = hs
            .into_iter()
            .flat_map(|h| h.join().expect("trial thread"))
            .collect();
        all.sort_by_key(|v| v.0);
        all.into_iter().map(|v| v.1).collect()
    });
    let found: Vec<f64> = errors.iter().flatten().copied().collect();
    let rms = (found.iter().map(|e| e * e).sum::<f64>() / found.len().max(1) as f64).sqrt();
    println!(
        "{} of {TRIALS} found, timing error rms {rms:.3} samples, largest {:.3}",
        found.len(),
        found.iter().fold(0.0f64, |a, e| a.max(e.abs()))
    );
    assert!(found.len() as u64 >= TRIALS * 9 / 10, "{errors:?}");
    assert!(rms <= MAX_RMS_SAMPLES, "rms {rms:.3} samples: {errors:?}");
}
