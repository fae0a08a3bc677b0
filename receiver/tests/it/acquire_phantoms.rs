//! Regression: phantom cells under a strong one (issue 3, "nothing else may be reported"). Over a 200 ms
//! window (the CLI default) a strong cell's PSS correlation sidelobes pass the noise-referenced PSS
//! threshold, and the SSS of another N_ID_2 at that timing passed its ratio test now and then: 9 of 240
//! single-cell captures (1.92 Msps, 6 PRB, -8..+10 dB per RE, `cellnav synth` with the parameters
//! below) reported a second cell without a MIB. A cell without a MIB under a confirmed one must now show
//! its CRS. These are the captures that failed, regenerated from their seeds.

use receiver::acquire::{acquire, AcquireConfig};
use receiver::synth::{generate, CellSpec, SynthConfig};

const FS: f64 = 1.92e6;

/// (per-RE SNR dB, trial) of the captures that gave a phantom; the cell's parameters follow from them
/// as in the sweep that found them.
const FAILED: [(i64, u64); 8] = [
    (10, 20),
    (0, 11),
    (0, 12),
    (0, 28),
    (-2, 4),
    (-2, 37),
    (-6, 32),
    (-8, 31),
];

#[test]
fn no_phantom_cell_under_a_strong_one() {
    for (snr, trial) in FAILED {
        let seed = trial * 7919 + snr.unsigned_abs() * 104_729;
        let pci = ((seed * 31) % 504) as u16;
        let mut cell = CellSpec::new(pci, 6);
        cell.ports = 2;
        cell.cfo = ((seed * 17) % 10_001) as f64 - 5_000.0;
        cell.sfn = (seed % 1024) as u16;
        let cfg = SynthConfig {
            sample_rate: Some(FS),
            duration_ms: 200.0,
            snr_db: Some(snr as f64),
            seed,
            center_frequency: None,
            datetime: None,
            start_offset: (seed * 13) % 19_200,
            datatype: Default::default(),
            carrier_phase: false,
            cells: vec![cell],
        };
        let (x, _) = generate(&cfg, "phantom").expect("synthesis");
        let found = acquire(&x, FS, &AcquireConfig::default()).expect("acquisition runs");
        let summary: Vec<_> = found
            .iter()
            .map(|c| (c.pci, c.psr, c.mib.is_some()))
            .collect();
        assert!(
            found.len() == 1 && found[0].pci == pci && found[0].mib.is_some(),
            "SNR {snr} dB, trial {trial}: PCI {pci} expected alone with its MIB, found {summary:?}"
        );
    }
}
