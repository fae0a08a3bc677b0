//! `cellnav synth` and `cellnav demo` as a user runs them: reproducible bytes, truth files in the shared
//! vectors' form, one-line errors with exit code 2 for impossible requests.

use crate::common;

use receiver::synth::Truth;
use std::path::Path;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_cellnav"))
}

use common::{shared, workspace_root};

/// The arguments that made iq_samples/pci1_n6_20ms (as written in iq_samples/README.md).
const PCI1_ARGS: &str = "--cell pci=1,n_rb=6 --duration-ms 20 --snr-db 10 --seed 1 --freq 1955e6 --datetime 2026-12-01T12:00:00Z";

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn same_seed_regenerates_the_iq_sample_byte_for_byte() {
    let readme =
        String::from_utf8(read(&workspace_root().join("iq_samples/README.md"))).expect("utf-8");
    assert!(
        readme.contains(PCI1_ARGS),
        "README documents the command that the test replays"
    );
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("pci1_n6_20ms");
    let st = bin()
        .arg("synth")
        .arg("--out")
        .arg(&out)
        .args(PCI1_ARGS.split(' '))
        .output()
        .expect("runs");
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    for ext in ["sigmf-data", "sigmf-meta"] {
        let a = read(&workspace_root().join(format!("iq_samples/pci1_n6_20ms.{ext}")));
        let b = read(&dir.path().join(format!("pci1_n6_20ms.{ext}")));
        assert!(a == b, "{ext} differs from the committed sample");
    }
    let a =
        Truth::read(&workspace_root().join("iq_samples/pci1_n6_20ms.truth.json")).expect("truth");
    let b = Truth::read(&dir.path().join("pci1_n6_20ms.truth.json")).expect("truth");
    assert_eq!(a, b);
    // And a different seed gives different noise.
    let out2 = dir.path().join("other");
    let st = bin()
        .arg("synth")
        .arg("--out")
        .arg(&out2)
        .args(PCI1_ARGS.replace("--seed 1", "--seed 2").split(' '))
        .output()
        .expect("runs");
    assert!(st.status.success());
    assert!(
        read(&dir.path().join("other.sigmf-data"))
            != read(&dir.path().join("pci1_n6_20ms.sigmf-data"))
    );
}

#[test]
fn every_iq_sample_has_a_truth_file_that_parses_and_a_small_data_file() {
    let dir = workspace_root().join("iq_samples");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).expect("iq_samples") {
        let p = e.expect("entry").path();
        let name = p
            .file_name()
            .and_then(|s| s.to_str())
            .unwrap_or_default()
            .to_string();
        if let Some(stem) = name.strip_suffix(".sigmf-data") {
            let len = std::fs::metadata(&p).expect("meta").len();
            assert!(len < 300_000, "{name}: {len} bytes");
            let t = Truth::read(&dir.join(format!("{stem}.truth.json"))).expect("truth parses");
            assert_eq!(t.samples * 4, len, "{name}: ci16 samples vs truth");
            n += 1;
        }
    }
    assert!(n >= 3, "{n} samples");
}

#[test]
fn shared_vector_truth_files_parse_with_the_truth_struct() {
    let Some(shared) = shared() else { return };
    let dir = shared.join("vectors/lte");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).expect("vectors/lte") {
        let p = e.expect("entry").path();
        if p.to_string_lossy().ends_with(".truth.json") {
            let t = Truth::read(&p).unwrap_or_else(|e| panic!("{e}"));
            assert!(!t.cells.is_empty());
            for c in &t.cells {
                assert_eq!(c.pci, 3 * c.n_id_1 + c.n_id_2, "{}", p.display());
            }
            n += 1;
        }
    }
    assert!(n >= 6, "{n} truth files");
}

#[test]
fn synth_output_reads_back_with_the_truth_geometry() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("two");
    let st = bin()
        .args([
            "synth",
            "--cell",
            "pci=17,n_rb=25,ports=2,cfo=1500",
            "--cell",
            "pci=250,n_rb=25,power_db=-3,delay=555.25,sfn=100",
            "--tap",
            "cell=17,delay_ns=300,gain_db=-6,phase_deg=90",
            "--snr-db",
            "10",
            "--duration-ms",
            "10",
            "--datatype",
            "cf32",
            "--start-offset",
            "1000",
            "--out",
        ])
        .arg(&out)
        .output()
        .expect("runs");
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let (info, x) = receiver::iq::read_capture(&dir.path().join("two.sigmf-meta")).expect("reads");
    let t = Truth::read(&dir.path().join("two.truth.json")).expect("truth");
    assert_eq!(x.len() as u64, t.samples);
    assert_eq!(t.samples, 76_800);
    assert_eq!(info.sample_rate, 7.68e6);
    assert_eq!(t.cells[1].frame_start_sample, 76_800.0 - 1000.0 + 555.25);
    assert_eq!(t.cells[1].sfn_at_frame_start, 101);
    assert_eq!(t.cells[0].taps.len(), 1);
    assert!(x.iter().all(|v| v.re.is_finite() && v.im.is_finite()));
}

#[test]
fn bad_flags_exit_2_with_one_line_naming_the_input() {
    let cases: &[(&[&str], &str)] = &[
        (&["--cell", "pci=504"], "pci"),
        (&["--cell", "pci=1,n_rb=7"], "n_rb"),
        (&["--cell", "pci=1,ports=3"], "ports"),
        (&["--cell", "pci=1,colour=red"], "colour"),
        (&["--cell", "pci=1,delay=nan"], "delay"),
        (&["--cell", "pci=1", "--snr-db", "nan"], "snr"),
        (&["--cell", "pci=1", "--duration-ms", "-5"], "duration"),
        (&["--cell", "pci=1", "--rate", "2.4e6"], "sample rate"),
        (
            &["--cell", "pci=1,n_rb=25", "--rate", "1.92e6"],
            "sample rate",
        ),
        (
            &["--cell", "pci=1", "--tap", "cell=2,delay_ns=100,gain_db=-3"],
            "--tap",
        ),
        (&["--cell", "pci=1,doppler=100"], "doppler"),
        (&["--cell", "pci=1", "--datetime", "yesterday"], "datetime"),
        (&["--config", "/nonexistent/synth.json"], "synth.json"),
        (&[], "no cell"),
    ];
    let dir = tempfile::tempdir().expect("tempdir");
    for (args, needle) in cases {
        let st = bin()
            .arg("synth")
            .arg("--out")
            .arg(dir.path().join("x"))
            .args(*args)
            .output()
            .expect("runs");
        let err = String::from_utf8_lossy(&st.stderr);
        assert_eq!(st.status.code(), Some(2), "{args:?}: {err}");
        let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("error:")).collect();
        assert_eq!(lines.len(), 1, "{args:?}: {err}");
        assert!(
            lines[0].contains(needle),
            "{args:?}: '{}' lacks '{needle}'",
            lines[0]
        );
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
    // A malformed config file and one with an unknown field.
    let cfg = dir.path().join("bad.json");
    for text in [
        "{\"duration_ms\": 10, \"cells\": [",
        "{\"duration_ms\": 10, \"cells\": [{\"pci\": 1}], \"colour\": 3}",
    ] {
        std::fs::write(&cfg, text).expect("write");
        let st = bin()
            .args(["synth", "--config"])
            .arg(&cfg)
            .arg("--out")
            .arg(dir.path().join("x"))
            .output()
            .expect("runs");
        let err = String::from_utf8_lossy(&st.stderr);
        assert_eq!(st.status.code(), Some(2), "{text}: {err}");
        assert!(err.contains("bad.json"), "{err}");
    }
}

#[test]
fn config_file_and_flags_merge() {
    let dir = tempfile::tempdir().expect("tempdir");
    let cfg = dir.path().join("c.json");
    std::fs::write(
        &cfg,
        r#"{"duration_ms": 5, "seed": 3, "datatype": "cf32",
            "cells": [{"pci": 7, "n_rb": 6, "taps": [{"delay_ns": 500, "gain_db": -6}]}]}"#,
    )
    .expect("write");
    let st = bin()
        .args(["synth", "--config"])
        .arg(&cfg)
        .args(["--duration-ms", "3", "--out"])
        .arg(dir.path().join("c"))
        .output()
        .expect("runs");
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let t = Truth::read(&dir.path().join("c.truth.json")).expect("truth");
    assert_eq!(
        t.samples, 5760,
        "3 ms at 1.92 Msps (flag overrides the file)"
    );
    assert_eq!(t.cells[0].taps.len(), 1);
    assert_eq!(
        std::fs::metadata(dir.path().join("c.sigmf-data"))
            .expect("data")
            .len(),
        5760 * 8
    );
}

#[test]
fn the_receiver_acquires_every_iq_sample_cell_at_its_truth() {
    // Cross-check with code written independently of the synthesiser: blind acquisition must find each
    // synthesised cell with its PCI, SFN, a passing MIB CRC and the truth's frame start.
    let dir = workspace_root().join("iq_samples");
    for stem in [
        "pci1_n6_20ms",
        "twocell_n6_tap_cfo",
        "pci301_n15_2ports_10ms",
        "pci0_n6_offset_snr0_30ms",
    ] {
        let t = Truth::read(&dir.join(format!("{stem}.truth.json"))).expect("truth");
        let st = bin()
            .args(["--log", "warn", "acquire", "--json"])
            .arg(dir.join(format!("{stem}.sigmf-meta")))
            .output()
            .expect("runs");
        assert!(
            st.status.success(),
            "{stem}: {}",
            String::from_utf8_lossy(&st.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&st.stdout).expect("JSON");
        let cells = v["cells"].as_array().cloned().unwrap_or_default();
        for tc in &t.cells {
            let c = cells
                .iter()
                .find(|c| c["pci"].as_u64() == Some(u64::from(tc.pci)))
                .unwrap_or_else(|| panic!("{stem}: PCI {} not found", tc.pci));
            let fs = c["frame_start_sample"].as_f64().unwrap_or(f64::NAN);
            assert!(
                (fs - tc.frame_start_sample).abs() < 0.5,
                "{stem} PCI {}: frame start {fs}",
                tc.pci
            );
            assert_eq!(
                c["sfn"].as_u64(),
                Some(u64::from(tc.sfn_at_frame_start)),
                "{stem} PCI {}",
                tc.pci
            );
            assert_eq!(
                c["mib"]["crc_ok"].as_bool(),
                Some(true),
                "{stem} PCI {}",
                tc.pci
            );
            assert_eq!(
                c["mib"]["ports"].as_u64(),
                Some(u64::from(tc.ports)),
                "{stem} PCI {}",
                tc.pci
            );
            let cfo = c["cfo_hz"].as_f64().unwrap_or(f64::NAN);
            let want = tc.cfo_hz.unwrap_or(0.0);
            assert!(
                (cfo - want).abs() < 20.0,
                "{stem} PCI {}: CFO {cfo} vs {want}",
                tc.pci
            );
        }
    }
}
