//! Blind acquisition on captures nobody here made: the srsRAN-generated LTE vectors (with truth) and
//! real over-the-air captures, where a CRC-passing MIB is the proof that a cell was found.

use crate::common;

use receiver::acquire::{acquire, AcquireConfig, CellReport};
use receiver::iq::read_capture;
use serde::Deserialize;
use std::path::Path;

#[derive(Deserialize)]
struct TruthCell {
    pci: u16,
    n_rb: u16,
    ports: u8,
    frame_start_sample: f64,
    sfn_at_frame_start: u16,
}

#[derive(Deserialize)]
struct Truth {
    cfo_hz: f64,
    cells: Vec<TruthCell>,
}

fn run(path: &Path) -> (f64, Vec<CellReport>) {
    let (info, x) = read_capture(path).expect("capture reads");
    let cells = acquire(&x, info.sample_rate, &AcquireConfig::default()).expect("acquisition runs");
    (info.sample_rate, cells)
}

/// Every cell of every srsRAN vector: PCI, frame timing within +-1 sample, carrier offset within 50 Hz,
/// and the MIB (N_RB, ports, SFN) exact; no cell that is not in the truth.
#[test]
fn srsran_vectors_every_cell_with_timing_cfo_and_mib() {
    let Some(shared) = common::shared() else {
        return;
    };
    let dir = shared.join("vectors/lte");
    let mut names: Vec<_> = std::fs::read_dir(&dir)
        .expect("vectors dir")
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.to_string_lossy().ends_with(".truth.json"))
        .collect();
    names.sort();
    assert!(names.len() >= 6, "expected the six srsRAN vectors");
    for truth_path in names {
        let stem = truth_path.to_string_lossy().replace(".truth.json", "");
        let truth: Truth =
            serde_json::from_str(&std::fs::read_to_string(&truth_path).expect("truth"))
                .expect("json");
        let (fs, cells) = run(Path::new(&format!("{stem}.sigmf-meta")));
        let frame_len = fs * 0.01;
        assert_eq!(
            cells.len(),
            truth.cells.len(),
            "{stem}: found {:?}",
            cells.iter().map(|c| c.pci).collect::<Vec<_>>()
        );
        for t in &truth.cells {
            let c = cells
                .iter()
                .find(|c| c.pci == t.pci)
                .unwrap_or_else(|| panic!("{stem}: PCI {} not found", t.pci));
            // Timing modulo a frame (a capture may show the truth's frame or the next one).
            let d = (c.frame_start_sample - t.frame_start_sample).rem_euclid(frame_len);
            let d = d.min(frame_len - d);
            assert!(
                d <= 1.0,
                "{stem} PCI {}: frame start {} vs {}",
                t.pci,
                c.frame_start_sample,
                t.frame_start_sample
            );
            assert!(
                (c.cfo_hz - truth.cfo_hz).abs() <= 50.0,
                "{stem} PCI {}: CFO {}",
                t.pci,
                c.cfo_hz
            );
            let mib = c
                .mib
                .as_ref()
                .unwrap_or_else(|| panic!("{stem} PCI {}: no MIB", t.pci));
            assert!(mib.crc_ok);
            assert_eq!(mib.n_rb, t.n_rb, "{stem}");
            assert_eq!(mib.ports, t.ports, "{stem}");
            // The truth's frame is the reported one when the timing agrees without wrapping.
            if (c.frame_start_sample - t.frame_start_sample).abs() <= 1.0 {
                assert_eq!(c.sfn, Some(t.sfn_at_frame_start), "{stem}");
                assert_eq!(mib.sfn, t.sfn_at_frame_start, "{stem}");
            }
        }
    }
}

/// srsRAN's real test capture: PCI 150, 2 ports, MIB 50 PRB, PHICH normal, Ng = 1, SFN/4 = 7.
#[test]
fn real_capture_pci150_mib() {
    let Some(shared) = common::shared() else {
        return;
    };
    let (_, cells) = run(&shared.join("vectors/real/srsran_testdata_pci150_1p92.sigmf-meta"));
    let c = cells.iter().find(|c| c.pci == 150).expect("PCI 150 found");
    let mib = c.mib.as_ref().expect("MIB decoded");
    assert_eq!((mib.n_rb, mib.ports, mib.sfn / 4), (50, 2, 7));
    assert_eq!(mib.phich_duration, receiver::lte::PhichDuration::Normal);
    assert_eq!(mib.phich_resource, receiver::lte::PhichResource::One);
}

/// The Amarisoft capture: 10 ms only, PCI 1, 1 port.
#[test]
fn real_capture_amarisoft_pci1() {
    let Some(shared) = common::shared() else {
        return;
    };
    let (_, cells) =
        run(&shared.join("vectors/real/srsran_testdata_amarisoft_pci1_1p92.sigmf-meta"));
    let c = cells.iter().find(|c| c.pci == 1).expect("PCI 1 found");
    assert_eq!(c.mib.as_ref().map(|m| m.ports), Some(1));
}

/// Over-the-air RTL-SDR and HackRF captures (80 ms, tens of kHz off, HackRF at 19.2 Msps): srsRAN
/// finds nothing in them. Each PCI below was found with a CRC-passing MIB when this test was written.
#[test]
fn real_over_the_air_captures_decode_mibs() {
    let Some(shared) = common::shared() else {
        return;
    };
    let expect: [(&str, u16); 6] = [
        ("f796_s1.92_bw1.2_0.08s_rtlsdr", 360),
        ("f806_s1.92_bw1.2_0.08s_rtlsdr", 300),
        ("f816_s1.92_bw1.2_0.08s_rtlsdr", 57),
        ("f1815_s1.92_from_dimitri_rtlsdr", 263),
        ("f1815_s1.92_from_dimitri_rtlsdr", 261),
        ("f1815.3_s19.2_bw20_0.08s_hackrf", 300),
    ];
    for (name, pci) in expect {
        let (_, cells) = run(&shared.join(format!("vectors/real/{name}.sigmf-meta")));
        let c = cells.iter().find(|c| c.pci == pci).unwrap_or_else(|| {
            panic!(
                "{name}: PCI {pci} not found in {:?}",
                cells.iter().map(|c| c.pci).collect::<Vec<_>>()
            )
        });
        assert!(
            c.mib.as_ref().is_some_and(|m| m.crc_ok),
            "{name}: PCI {pci} without MIB"
        );
    }
}

/// White noise only: no cell, exit 0 (not an error).
#[test]
fn noise_only_capture_finds_no_cell() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand::rngs::StdRng::seed_from_u64(11);
    for trial in 0..3 {
        let x: Vec<receiver::Complex32> = (0..(1.92e6 * 0.04) as usize)
            .map(|_| receiver::Complex32::new(rng.gen::<f32>() - 0.5, rng.gen::<f32>() - 0.5))
            .collect();
        let cells = acquire(&x, 1.92e6, &AcquireConfig::default()).expect("runs");
        assert!(
            cells.is_empty(),
            "trial {trial}: false cells {:?}",
            cells.iter().map(|c| c.pci).collect::<Vec<_>>()
        );
    }
}

/// Captures shorter than a half-frame, or slower than 1.92 Msps, are errors.
#[test]
fn too_short_or_too_slow_is_an_error() {
    let x = vec![receiver::Complex32::new(0.1, 0.0); 5000];
    assert!(acquire(&x, 1.92e6, &AcquireConfig::default()).is_err());
    let x = vec![receiver::Complex32::new(0.1, 0.0); 50_000];
    assert!(acquire(&x, 1.0e6, &AcquireConfig::default()).is_err());
}
