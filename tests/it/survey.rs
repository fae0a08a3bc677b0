//! `cellnav survey` on a 30.72 Msps capture built at test time from three srsRAN vectors (25, 15 and
//! 6 PRB) on three band-3 raster points under one common oscillator error, and its bad inputs.

use crate::common;

use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use receiver::dsp::resample::resample_fft;
use receiver::dsp::rotate::rotate_in_place;
use receiver::iq::read_capture;
use receiver::survey::{SurveyConfig, SurveyReport, Surveyor, Wideband};
use receiver::Complex32;
use std::path::Path;
use std::process::{Command, Output};

const FS: f64 = 30.72e6;
/// 40 ms: four frames, the acquisition's early path and MIB combining both have room.
const SAMPLES: usize = 1_228_800;
/// The capture's centre, between the carriers (so the survey cannot start on one).
const CENTRE_HZ: f64 = 1842.5e6;
/// The receiver's oscillator error: every carrier appears shifted by f_c x this.
const PPM: f64 = 3.0;

/// One carrier of the built capture and what the survey must report for it.
struct Carrier {
    /// The srsRAN vector (in ../shared/vectors/lte).
    name: &'static str,
    /// The vector's own carrier offset, from its truth file, Hz.
    own_cfo: f64,
    /// Carrier centre, Hz, and its EARFCN (band 3).
    f_c: f64,
    earfcn: u32,
    pci: u16,
    n_rb: u16,
    ports: u8,
    /// Total power relative to the 25 PRB carrier, dB.
    level_db: f64,
}

const CARRIERS: [Carrier; 3] = [
    Carrier {
        name: "srsran_pci123_n25_clean",
        own_cfo: 0.0,
        f_c: 1835.0e6,
        earfcn: 1500,
        pci: 123,
        n_rb: 25,
        ports: 1,
        level_db: 0.0,
    },
    Carrier {
        name: "srsran_pci301_n15_2ports",
        own_cfo: 0.0,
        f_c: 1846.3e6,
        earfcn: 1613,
        pci: 301,
        n_rb: 15,
        ports: 2,
        level_db: -3.0,
    },
    Carrier {
        name: "srsran_pci0_n6_snr0",
        own_cfo: 1500.0,
        f_c: 1851.7e6,
        earfcn: 1667,
        pci: 0,
        n_rb: 6,
        ports: 1,
        level_db: -3.0,
    },
];

/// The three carriers at 30.72 Msps, each resampled from its vector, its own offset removed,
/// scaled to unit power (plus its level), placed at its centre offset plus f_c x PPM, summed with
/// white noise 10 dB under the 25 PRB carrier's power per subcarrier. Shorter vectors are padded
/// with zeros.
fn build(shared: &Path) -> Vec<Complex32> {
    let mut sum = vec![Complex32::default(); SAMPLES];
    for k in &CARRIERS {
        let (name, own_cfo, f_c, level_db) = (k.name, k.own_cfo, k.f_c, k.level_db);
        let path = shared.join(format!("vectors/lte/{name}.sigmf-meta"));
        let (info, mut x) = read_capture(&path).expect("srsRAN vector reads");
        rotate_in_place(&mut x, -own_cfo, info.sample_rate, 0.0);
        let keep = ((SAMPLES as f64) * info.sample_rate / FS) as usize;
        x.truncate(keep);
        let mut y = resample_fft(&x, info.sample_rate, FS).expect("resample");
        let p = y.iter().map(|v| f64::from(v.norm_sqr())).sum::<f64>() / y.len() as f64;
        let g = (10f64.powf(level_db / 10.0) / p).sqrt() as f32;
        let shift = f_c - CENTRE_HZ + f_c * PPM * 1e-6;
        rotate_in_place(&mut y, shift, FS, 0.0);
        for (s, v) in sum.iter_mut().zip(&y) {
            *s += v * g;
        }
    }
    // 25 PRB: unit power over 300 subcarriers of the 2048 at 30.72 Msps.
    let noise_power = 2048.0 / 300.0 / 10.0;
    let sd = (noise_power / 2.0f64).sqrt() as f32;
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(23);
    for s in &mut sum {
        *s += Complex32::new(
            rng.sample::<f32, _>(StandardNormal) * sd,
            rng.sample::<f32, _>(StandardNormal) * sd,
        );
    }
    sum
}

fn survey(x: &[Complex32], centre: f64) -> SurveyReport {
    Surveyor::new(&SurveyConfig::default())
        .expect("config")
        .process(Wideband {
            samples: x,
            sample_rate: FS,
            center_frequency_hz: centre,
        })
        .expect("survey runs")
}

/// Every carrier: its EARFCN and band, the PCI, N_RB and ports from the MIB, the frequency error
/// PPM within 0.03 ppm (55 Hz at 1.84 GHz); no other cell. The same capture declared at 1000.5 MHz
/// (outside every band): the same cells, reported without EARFCN or band, and the survey goes on.
#[test]
fn three_srsran_carriers_at_30_72_msps_with_a_common_ppm_error() {
    let Some(shared) = common::shared() else {
        return;
    };
    let x = build(&shared);
    let r = survey(&x, CENTRE_HZ);
    for c in &r.cells {
        println!(
            "EARFCN {:?} band {:?} {:.1} MHz PCI {} N_RB {:?} ports {:?} RSRP {:?} dBFS RSRQ {:?} SINR {:?} CFO {:.1} Hz ppm {:.4}",
            c.earfcn, c.band, c.frequency_hz / 1e6, c.pci, c.n_rb, c.ports, c.rsrp_dbfs, c.rsrq_db, c.sinr_db, c.cfo_hz, c.ppm
        );
    }
    println!("{} acquisitions, occupied {:?}", r.acquisitions, r.occupied);
    assert_eq!(r.carriers, 3);
    assert_eq!(
        r.cells.len(),
        3,
        "{:?}",
        r.cells.iter().map(|c| c.pci).collect::<Vec<_>>()
    );
    for k in &CARRIERS {
        let (name, f_c, earfcn, pci, n_rb, ports) =
            (k.name, k.f_c, k.earfcn, k.pci, k.n_rb, k.ports);
        let c = r
            .cells
            .iter()
            .find(|c| c.pci == pci)
            .unwrap_or_else(|| panic!("{name}: PCI {pci} not found"));
        assert_eq!(c.earfcn, Some(earfcn), "{name}");
        assert_eq!(c.band, Some(3), "{name}");
        assert_eq!(c.frequency_hz, f_c, "{name}");
        assert_eq!(c.n_rb, Some(n_rb), "{name}");
        assert_eq!(c.ports, Some(ports), "{name}");
        assert!((c.ppm - PPM).abs() < 0.03, "{name}: {} ppm", c.ppm);
        assert!(
            (c.correction_factor - (1.0 + PPM * 1e-6)).abs() < 3e-8,
            "{name}"
        );
        assert!(c.rsrp_dbfs.is_some() && c.sinr_db.is_some(), "{name}");
    }
    assert!(r.out_of_band_hz.is_empty());

    let moved = survey(&x, 1000.5e6);
    let mut pcis: Vec<u16> = moved.cells.iter().map(|c| c.pci).collect();
    pcis.sort_unstable();
    assert_eq!(pcis, vec![0, 123, 301]);
    assert!(moved
        .cells
        .iter()
        .all(|c| c.earfcn.is_none() && c.band.is_none()));
    assert_eq!(moved.out_of_band_hz.len(), 3);
}

/// RSRP tracks the carriers' levels: the 15 PRB carrier at -3 dB total power spreads it over 180
/// subcarriers, the 25 PRB one at 0 dB over 300, so per RE the 15 PRB carrier is 10 log10(300 /
/// 180) - 3 = -0.78 dB from it when both load every RE alike (srsRAN's pdsch_enodeb fills the
/// grid); within 1.5 dB. The 25 PRB carrier's per-RE SINR is the 10 dB the noise was set to,
/// within 3 dB.
#[test]
fn rsrp_follows_the_power_per_subcarrier() {
    let Some(shared) = common::shared() else {
        return;
    };
    let r = survey(&build(&shared), CENTRE_HZ);
    let of = |pci: u16| r.cells.iter().find(|c| c.pci == pci).expect("cell found");
    let (a, b) = (of(123), of(301));
    let (ra, rb) = (a.rsrp_dbfs.expect("rsrp"), b.rsrp_dbfs.expect("rsrp"));
    let sinr = a.sinr_db.expect("sinr");
    println!(
        "RSRP 123 {ra:.2} 301 {rb:.2} SINR {sinr:.2} {:?}",
        b.sinr_db
    );
    let expected = 10.0 * (300.0f64 / 180.0).log10() - 3.0;
    assert!(
        (rb - ra - expected).abs() < 1.5,
        "RSRP difference {} vs {expected}",
        rb - ra
    );
    assert!((sinr - 10.0).abs() < 3.0, "SINR {sinr}");
}

/// White noise alone: no carrier, no error.
#[test]
fn noise_only_finds_no_carrier() {
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(7);
    let x: Vec<Complex32> = (0..(7.68e6 * 0.04) as usize)
        .map(|_| Complex32::new(rng.sample(StandardNormal), rng.sample(StandardNormal)))
        .collect();
    let r = Surveyor::new(&SurveyConfig::default())
        .expect("config")
        .process(Wideband {
            samples: &x,
            sample_rate: 7.68e6,
            center_frequency_hz: CENTRE_HZ,
        })
        .expect("survey runs");
    assert!(r.cells.is_empty(), "{:?}", r.cells);
    assert_eq!(r.carriers, 0);
}

fn cellnav(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_cellnav"))
        .args(args)
        .output()
        .expect("run cellnav")
}

/// A raw fc32 noise file of `n` samples.
fn noise_file(dir: &Path, n: usize) -> String {
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(9);
    let mut bytes = Vec::with_capacity(8 * n);
    for _ in 0..2 * n {
        let v: f32 = rng.sample::<f32, _>(StandardNormal) * 0.01;
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    let p = dir.join("noise.cf32");
    std::fs::write(&p, bytes).expect("write");
    p.display().to_string()
}

fn stderr_lines(o: &Output) -> Vec<String> {
    String::from_utf8_lossy(&o.stderr)
        .lines()
        .map(str::to_owned)
        .collect()
}

/// No carrier: exit 0, one line saying so, and an empty cell list in the JSON. A centre outside
/// every band: said, and the survey goes on (exit 0). A capture narrower than 1.92 Msps, or one
/// without a centre frequency: exit 2, one line naming the capture.
#[test]
fn cli_no_carrier_out_of_band_and_bad_input() {
    let dir = tempfile::tempdir().expect("tempdir");
    let f = noise_file(dir.path(), (3.84e6 * 0.03) as usize);
    let out = dir.path().join("s.json");
    let o = cellnav(&[
        "survey",
        &f,
        "--format",
        "fc32",
        "--rate",
        "3.84e6",
        "--freq",
        "1842.5e6",
        "--out",
        out.to_str().expect("path"),
    ]);
    assert_eq!(o.status.code(), Some(0), "{:?}", stderr_lines(&o));
    assert!(
        stderr_lines(&o)
            .iter()
            .any(|l| l.contains("no LTE carrier found")),
        "{:?}",
        stderr_lines(&o)
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).expect("json written")).expect("json");
    assert_eq!(v["cells"].as_array().map(Vec::len), Some(0));

    let o = cellnav(&[
        "survey", &f, "--format", "fc32", "--rate", "3.84e6", "--freq", "1000.5e6",
    ]);
    assert_eq!(o.status.code(), Some(0));
    assert!(stderr_lines(&o)
        .iter()
        .any(|l| l.contains("outside every LTE band")));

    for args in [
        vec!["--format", "fc32", "--rate", "1.0e6", "--freq", "1842.5e6"],
        vec!["--format", "fc32", "--rate", "3.84e6"],
    ] {
        let mut a = vec!["survey", f.as_str()];
        a.extend(args.iter().copied());
        let o = cellnav(&a);
        let lines = stderr_lines(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {lines:?}");
        assert_eq!(lines.len(), 1, "{args:?}: {lines:?}");
        assert!(lines[0].contains("noise.cf32"), "{lines:?}");
    }
}

/// The USRP sweep's bad requests, each one line and exit 2 before any radio is touched: no EARFCN
/// list, an EARFCN of no band, `--earfcn` with a capture file, neither a capture nor a source, both;
/// and (built without `uhd`) the source itself.
#[test]
fn cli_uhd_sweep_bad_requests() {
    let dir = tempfile::tempdir().expect("tempdir");
    let f = noise_file(dir.path(), 10_000);
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["survey", "--source", "uhd:type=b200"], "--earfcn"),
        (
            vec![
                "survey",
                "--source",
                "uhd:type=b200",
                "--earfcn",
                "1300,99999",
            ],
            "--earfcn 99999",
        ),
        (
            vec![
                "survey", &f, "--format", "fc32", "--rate", "3.84e6", "--earfcn", "1300",
            ],
            "only with a USRP",
        ),
        (vec!["survey"], "no CAPTURE"),
        (
            vec![
                "survey",
                &f,
                "--source",
                "uhd:type=b200",
                "--earfcn",
                "1300",
            ],
            "give one of them",
        ),
    ];
    for (args, want) in cases {
        let o = cellnav(&args);
        let lines = stderr_lines(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {lines:?}");
        assert_eq!(lines.len(), 1, "{args:?}: {lines:?}");
        assert!(lines[0].contains(want), "{args:?}: {lines:?}");
    }
    if !cfg!(feature = "uhd") {
        let o = cellnav(&["survey", "--source", "uhd:type=b200", "--earfcn", "1300"]);
        let lines = stderr_lines(&o);
        assert_eq!(o.status.code(), Some(2), "{lines:?}");
        assert!(lines[0].contains("without USRP support"), "{lines:?}");
    }
}

/// The gain for dBm: a SigMF `core:gain` is reported as the survey's gain, and `--gain-db`
/// overrides it.
#[test]
fn cli_gain_from_sigmf_and_flag() {
    let dir = tempfile::tempdir().expect("tempdir");
    let raw = noise_file(dir.path(), (3.84e6 * 0.03) as usize);
    let data = dir.path().join("g.sigmf-data");
    std::fs::rename(&raw, &data).expect("rename");
    let meta = dir.path().join("g.sigmf-meta");
    let text = serde_json::json!({
        "global": {"core:datatype": "cf32_le", "core:sample_rate": 3.84e6, "core:version": "1.2.0",
                   "core:gain": 31.5},
        "captures": [{"core:sample_start": 0, "core:frequency": 1842.5e6}],
        "annotations": []
    });
    std::fs::write(&meta, text.to_string()).expect("meta");
    let m = meta.to_str().expect("path");
    for (extra, want) in [(vec![], 31.5), (vec!["--gain-db", "-12"], -12.0)] {
        let mut a = vec!["survey", m, "--json"];
        a.extend(extra.iter().copied());
        let o = cellnav(&a);
        assert_eq!(o.status.code(), Some(0), "{:?}", stderr_lines(&o));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json on stdout");
        assert_eq!(v["gain_db"].as_f64(), Some(want), "{extra:?}");
    }
}

/// Generator-made (no ../shared needed): a 19.2 Msps capture (the FIR channeliser) centred at
/// 1815.3 MHz holding two 25 PRB carriers 5 MHz apart (1812.5 and 1817.5 MHz: their occupied
/// bands 0.5 MHz apart, one occupied span) and a 6 PRB carrier at 1807.0 MHz, all seen through a
/// -5 ppm oscillator: the span is split at the first carrier found and all three carriers come out
/// with EARFCN, PCI, N_RB and the ppm within 0.03.
#[test]
fn adjacent_carriers_at_19_2_msps_from_the_generator() {
    use receiver::synth::{generate, CellSpec, SynthConfig};
    let fs = 19.2e6;
    let centre = 1815.3e6;
    let ppm = -5.0;
    // (PCI, N_RB, centre Hz, EARFCN, power dB)
    let carriers = [
        (77u16, 25u16, 1812.5e6, 1275u32, 0.0),
        (250, 25, 1817.5e6, 1325, -2.0),
        (11, 6, 1807.0e6, 1220, -3.0),
    ];
    let mut sum: Vec<Complex32> = Vec::new();
    for (i, &(pci, n_rb, f_c, _, power_db)) in carriers.iter().enumerate() {
        let mut cell = CellSpec::new(pci, n_rb);
        cell.sfn = 10 * i as u16;
        let cfg = SynthConfig {
            sample_rate: Some(fs),
            duration_ms: 40.0,
            snr_db: None,
            seed: 1 + i as u64,
            center_frequency: Some(f_c),
            datetime: None,
            start_offset: 777 * i as u64,
            datatype: Default::default(),
            carrier_phase: false,
            cells: vec![cell],
        };
        let (mut x, _) = generate(&cfg, "survey_adjacent").expect("synth");
        let p = x.iter().map(|v| f64::from(v.norm_sqr())).sum::<f64>() / x.len() as f64;
        let g = (10f64.powf(power_db / 10.0) / p).sqrt() as f32;
        rotate_in_place(&mut x, f_c - centre + f_c * ppm * 1e-6, fs, 0.0);
        if sum.is_empty() {
            sum = vec![Complex32::default(); x.len()];
        }
        for (s, v) in sum.iter_mut().zip(&x) {
            *s += v * g;
        }
    }
    // 10 dB under the first carrier per subcarrier (1280-point FFT at 19.2 Msps, 300 subcarriers).
    let sd = (1280.0 / 300.0 / 10.0 / 2.0f64).sqrt() as f32;
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(41);
    for s in &mut sum {
        *s += Complex32::new(
            rng.sample::<f32, _>(StandardNormal) * sd,
            rng.sample::<f32, _>(StandardNormal) * sd,
        );
    }
    let r = Surveyor::new(&SurveyConfig::default())
        .expect("config")
        .process(Wideband {
            samples: &sum,
            sample_rate: fs,
            center_frequency_hz: centre,
        })
        .expect("survey runs");
    for c in &r.cells {
        println!(
            "EARFCN {:?} {:.1} MHz PCI {} N_RB {:?} ppm {:.4}",
            c.earfcn,
            c.frequency_hz / 1e6,
            c.pci,
            c.n_rb,
            c.ppm
        );
    }
    println!("{} acquisitions, occupied {:?}", r.acquisitions, r.occupied);
    assert_eq!(
        r.cells.len(),
        3,
        "{:?}",
        r.cells.iter().map(|c| c.pci).collect::<Vec<_>>()
    );
    for &(pci, n_rb, f_c, earfcn, _) in &carriers {
        let c = r
            .cells
            .iter()
            .find(|c| c.pci == pci)
            .unwrap_or_else(|| panic!("PCI {pci} not found"));
        assert_eq!(
            (c.earfcn, c.band, c.n_rb),
            (Some(earfcn), Some(3), Some(n_rb)),
            "PCI {pci}"
        );
        assert_eq!(c.frequency_hz, f_c, "PCI {pci}");
        assert!((c.ppm - ppm).abs() < 0.03, "PCI {pci}: {} ppm", c.ppm);
    }
}
