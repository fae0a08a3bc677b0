//! `cellnav info` end to end: right on every capture in ../shared/vectors, and every kind of bad input
//! gives exit code 2 and one `error:` line naming the file, never a panic.

use crate::common;

use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn cellnav(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_cellnav"))
        .args(args)
        .output()
        .expect("run cellnav")
}

/// Bytes per complex sample of a SigMF datatype, from the SigMF spec's table (independent of the code).
fn sigmf_sample_bytes(dt: &str) -> u64 {
    match dt {
        "cf64_le" | "cf64_be" => 16,
        "cf32_le" | "cf32_be" => 8,
        "ci16_le" | "ci16_be" => 4,
        "ci8" | "cu8" => 2,
        other => panic!("datatype {other} not expected in the shared vectors"),
    }
}

#[test]
fn info_matches_the_meta_on_every_shared_capture() {
    let Some(shared) = common::shared() else {
        return;
    };
    let mut seen = 0;
    for sub in ["lte", "real"] {
        let mut metas: Vec<PathBuf> = std::fs::read_dir(shared.join("vectors").join(sub))
            .expect("list vectors")
            .map(|e| e.expect("entry").path())
            .filter(|p| p.to_string_lossy().ends_with(".sigmf-meta"))
            .collect();
        metas.sort();
        for meta_path in metas {
            let meta: Value =
                serde_json::from_str(&std::fs::read_to_string(&meta_path).expect("meta"))
                    .expect("json");
            let data_path = PathBuf::from(
                meta_path
                    .to_string_lossy()
                    .replace(".sigmf-meta", ".sigmf-data"),
            );
            let dt = meta["global"]["core:datatype"].as_str().expect("datatype");
            let fs = meta["global"]["core:sample_rate"].as_f64().expect("rate");
            let samples =
                std::fs::metadata(&data_path).expect("data").len() / sigmf_sample_bytes(dt);
            let out = cellnav(&["info", meta_path.to_str().expect("utf8")]);
            assert!(
                out.status.success(),
                "{}: {}",
                meta_path.display(),
                String::from_utf8_lossy(&out.stderr)
            );
            let info: Value = serde_json::from_slice(&out.stdout).expect("info JSON");
            let name = meta_path.display();
            assert_eq!(info["datatype"], json!(dt), "{name}");
            assert_eq!(info["sample_rate"].as_f64(), Some(fs), "{name}");
            assert_eq!(info["samples"].as_u64(), Some(samples), "{name}");
            let dur = info["duration_s"].as_f64().expect("duration");
            assert!(
                (dur - samples as f64 / fs).abs() < 1e-12,
                "{name}: duration {dur}"
            );
            let cap = &meta["captures"][0];
            assert_eq!(
                info["center_frequency"].as_f64(),
                cap["core:frequency"].as_f64(),
                "{name}"
            );
            let want_t = cap["core:datetime"]
                .as_str()
                .map(|s| receiver::time::Timestamp::parse_rfc3339(s).expect("t"));
            let got_t = info["datetime"]
                .as_str()
                .map(|s| receiver::time::Timestamp::parse_rfc3339(s).expect("t"));
            assert_eq!(got_t, want_t, "{name}: datetime");
            if sigmf_sample_bytes(dt) >= 8 {
                assert_eq!(
                    info["non_finite"].as_u64(),
                    Some(0),
                    "{name}: float files are scanned"
                );
            }
            // The base name and the data file name give the same answer.
            let out2 = cellnav(&["info", data_path.to_str().expect("utf8")]);
            let info2: Value = serde_json::from_slice(&out2.stdout).expect("info JSON");
            assert_eq!(info2["samples"], info["samples"]);
            seen += 1;
        }
    }
    // The README lists 6 srsRAN captures and 12 real ones.
    assert!(seen >= 18, "only {seen} shared captures found");
    // A figure the README states independently of the file sizes.
    let pci150 = shared.join("vectors/real/srsran_testdata_pci150_1p92.sigmf-meta");
    let info: Value =
        serde_json::from_slice(&cellnav(&["info", pci150.to_str().expect("utf8")]).stdout)
            .expect("json");
    assert_eq!(info["samples"].as_u64(), Some(9601));
}

/// Asserts a failed run: exit code 2, exactly one `error:` line that names `needle`, and no panic.
fn assert_user_error(out: &Output, needle: &str, what: &str) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        out.status.code(),
        Some(2),
        "{what}: exit code; stderr: {err}"
    );
    assert!(!err.contains("panicked"), "{what}: panicked: {err}");
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "{what}: want one line, got: {err}");
    assert!(lines[0].starts_with("error: "), "{what}: {err}");
    assert!(
        lines[0].contains(needle),
        "{what}: does not name {needle}: {err}"
    );
}

fn write_pair(dir: &Path, name: &str, meta: &str, data: &[u8]) -> PathBuf {
    let meta_path = dir.join(format!("{name}.sigmf-meta"));
    std::fs::write(&meta_path, meta).expect("meta");
    std::fs::write(dir.join(format!("{name}.sigmf-data")), data).expect("data");
    meta_path
}

fn meta_with(dt: &str, rate: Value, extra_global: Value, annotations: Value) -> String {
    let mut g = json!({"core:datatype": dt, "core:sample_rate": rate, "core:version": "1.2.0"});
    if let (Some(g), Some(e)) = (g.as_object_mut(), extra_global.as_object()) {
        g.extend(e.clone());
    }
    json!({"global": g, "captures": [{"core:sample_start": 0}], "annotations": annotations})
        .to_string()
}

#[test]
fn truncated_sigmf_data_is_a_one_line_error() {
    let dir = tempfile::tempdir().expect("tempdir");
    let m = write_pair(
        dir.path(),
        "trunc",
        &meta_with("ci16_le", json!(1e6), json!({}), json!([])),
        &[0u8; 4 * 100 + 2],
    );
    let out = cellnav(&["info", m.to_str().expect("utf8")]);
    assert_user_error(&out, "trunc.sigmf-data", "truncated");
    assert!(String::from_utf8_lossy(&out.stderr).contains("truncated"));
}

#[test]
fn data_shorter_than_the_meta_says_is_an_error() {
    let dir = tempfile::tempdir().expect("tempdir");
    // An annotation that ends past the data.
    let anns = json!([{"core:sample_start": 50, "core:sample_count": 100}]);
    let m = write_pair(
        dir.path(),
        "short_ann",
        &meta_with("ci16_le", json!(1e6), json!({}), anns),
        &[0u8; 4 * 100],
    );
    assert_user_error(
        &cellnav(&["info", m.to_str().expect("utf8")]),
        "short_ann",
        "annotation past the end",
    );
    // A capture segment that starts past the data.
    let meta = json!({"global": {"core:datatype": "ci8", "core:sample_rate": 1e6},
        "captures": [{"core:sample_start": 0}, {"core:sample_start": 500}], "annotations": []});
    let m = write_pair(dir.path(), "short_seg", &meta.to_string(), &[0u8; 2 * 100]);
    assert_user_error(
        &cellnav(&["info", m.to_str().expect("utf8")]),
        "short_seg",
        "segment past the end",
    );
    // A declared global sample count larger than the data.
    let m = write_pair(
        dir.path(),
        "short_count",
        &meta_with(
            "cu8",
            json!(1e6),
            json!({"core:sample_count": 101}),
            json!([]),
        ),
        &[0u8; 200],
    );
    let out = cellnav(&["info", m.to_str().expect("utf8")]);
    assert_user_error(&out, "short_count", "sample_count larger");
    assert!(String::from_utf8_lossy(&out.stderr).contains("shorter"));
}

#[test]
fn data_longer_than_the_meta_says_is_an_error() {
    let dir = tempfile::tempdir().expect("tempdir");
    let m = write_pair(
        dir.path(),
        "long",
        &meta_with(
            "cu8",
            json!(1e6),
            json!({"core:sample_count": 99}),
            json!([]),
        ),
        &[0u8; 200],
    );
    let out = cellnav(&["info", m.to_str().expect("utf8")]);
    assert_user_error(&out, "long.sigmf-data", "sample_count smaller");
    assert!(String::from_utf8_lossy(&out.stderr).contains("longer"));
}

#[test]
fn unknown_datatype_is_an_error_naming_the_meta() {
    let dir = tempfile::tempdir().expect("tempdir");
    for dt in ["ci12_le", "rf32_le"] {
        let m = write_pair(
            dir.path(),
            "odd",
            &meta_with(dt, json!(1e6), json!({}), json!([])),
            &[0u8; 64],
        );
        let out = cellnav(&["info", m.to_str().expect("utf8")]);
        assert_user_error(&out, "odd.sigmf-meta", dt);
        assert!(String::from_utf8_lossy(&out.stderr).contains(dt));
    }
}

#[test]
fn missing_or_malformed_meta_is_an_error_naming_the_meta() {
    let dir = tempfile::tempdir().expect("tempdir");
    let data = dir.path().join("orphan.sigmf-data");
    std::fs::write(&data, [0u8; 16]).expect("data");
    assert_user_error(
        &cellnav(&["info", data.to_str().expect("utf8")]),
        "orphan.sigmf-meta",
        "missing meta",
    );
    for (i, bad) in ["{ \"global\": ", "[]", "{\"global\": {\"core:sample_rate\": 1e6}}", "{\"global\": {\"core:datatype\": \"ci8\"}}",
        "{\"global\": {\"core:datatype\": \"ci8\", \"core:sample_rate\": \"fast\"}}",
        "{\"global\": {\"core:datatype\": \"ci8\", \"core:sample_rate\": 1e6}, \"captures\": [{\"core:sample_start\": 0, \"core:datetime\": \"yesterday\"}]}"]
    .iter()
    .enumerate()
    {
        let name = format!("bad{i}");
        let m = write_pair(dir.path(), &name, bad, &[0u8; 16]);
        assert_user_error(&cellnav(&["info", m.to_str().expect("utf8")]), &format!("{name}.sigmf-meta"), bad);
    }
}

#[test]
fn sample_rate_not_above_zero_is_an_error() {
    let dir = tempfile::tempdir().expect("tempdir");
    for (i, rate) in [json!(0.0), json!(-1.92e6)].into_iter().enumerate() {
        let name = format!("rate{i}");
        let m = write_pair(
            dir.path(),
            &name,
            &meta_with("ci16_le", rate, json!({}), json!([])),
            &[0u8; 16],
        );
        assert_user_error(
            &cellnav(&["info", m.to_str().expect("utf8")]),
            &name,
            "rate <= 0",
        );
    }
    let raw = dir.path().join("usrp.dat");
    std::fs::write(&raw, [0u8; 16]).expect("raw");
    for rate in ["0", "-5", "NaN"] {
        let out = cellnav(&[
            "info",
            raw.to_str().expect("utf8"),
            "--format",
            "sc16",
            "--rate",
            rate,
        ]);
        assert_user_error(&out, "usrp.dat", rate);
    }
}

#[test]
fn non_finite_samples_are_counted_and_reported_not_fatal() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut data = Vec::new();
    for v in [0.5f32, 0.25, f32::NAN, 0.0, 1.0, f32::INFINITY, -0.5, 0.5] {
        data.extend_from_slice(&v.to_le_bytes());
    }
    let m = write_pair(
        dir.path(),
        "nan",
        &meta_with("cf32_le", json!(1e6), json!({}), json!([])),
        &data,
    );
    let out = cellnav(&["info", m.to_str().expect("utf8")]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let info: Value = serde_json::from_slice(&out.stdout).expect("json");
    assert_eq!(info["samples"].as_u64(), Some(4));
    assert_eq!(info["non_finite"].as_u64(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("nan.sigmf-meta") && err.contains("2 NaN/Inf"),
        "{err}"
    );
    let out = cellnav(&["info", m.to_str().expect("utf8"), "--no-scan"]);
    let info: Value = serde_json::from_slice(&out.stdout).expect("json");
    assert_eq!(info["non_finite"], Value::Null);
}

#[test]
fn bad_flags_and_raw_file_errors_name_the_input() {
    let dir = tempfile::tempdir().expect("tempdir");
    let raw = dir.path().join("rx.sc16");
    std::fs::write(&raw, [0u8; 4 * 10 + 3]).expect("raw");
    let r = raw.to_str().expect("utf8");
    // Unknown flag: clap's usage error, exit 2, names the flag.
    let out = cellnav(&["info", r, "--bogus"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--bogus") && !err.contains("panicked"),
        "{err}"
    );
    assert_user_error(&cellnav(&["info", r]), "rx.sc16", "raw without --format");
    assert_user_error(
        &cellnav(&["info", r, "--format", "s12", "--rate", "1e6"]),
        "rx.sc16",
        "bad format",
    );
    assert_user_error(
        &cellnav(&["info", r, "--format", "sc16"]),
        "rx.sc16",
        "format without rate",
    );
    assert_user_error(
        &cellnav(&["info", r, "--rate", "1e6"]),
        "rx.sc16",
        "rate without format",
    );
    assert_user_error(
        &cellnav(&["info", r, "--format", "sc16", "--rate", "1e6"]),
        "rx.sc16",
        "truncated raw",
    );
    let raw8 = dir.path().join("rx.sc8");
    std::fs::write(&raw8, [0u8; 2 * 21]).expect("raw");
    let out = cellnav(&[
        "info",
        raw8.to_str().expect("utf8"),
        "--format",
        "sc8",
        "--rate",
        "1e6",
        "--freq",
        "7.5e8",
    ]);
    assert!(out.status.success());
    let info: Value = serde_json::from_slice(&out.stdout).expect("json");
    assert_eq!(info["samples"].as_u64(), Some(21));
    assert_eq!(info["center_frequency"].as_f64(), Some(7.5e8));
    let missing = dir.path().join("nothing_here.dat");
    assert_user_error(
        &cellnav(&["info", missing.to_str().expect("utf8")]),
        "nothing_here.dat",
        "missing file",
    );
}

#[test]
fn bad_wav_files_are_one_line_errors() {
    let dir = tempfile::tempdir().expect("tempdir");
    let wav = |channels: u16, bits: u16, data_decl: u32, data: &[u8]| {
        let mut v = b"RIFF".to_vec();
        v.extend_from_slice(&(36 + data.len() as u32).to_le_bytes());
        v.extend_from_slice(b"WAVEfmt ");
        v.extend_from_slice(&16u32.to_le_bytes());
        v.extend_from_slice(&1u16.to_le_bytes());
        v.extend_from_slice(&channels.to_le_bytes());
        v.extend_from_slice(&48_000u32.to_le_bytes());
        let block = channels * bits / 8;
        v.extend_from_slice(&(48_000 * u32::from(block)).to_le_bytes());
        v.extend_from_slice(&block.to_le_bytes());
        v.extend_from_slice(&bits.to_le_bytes());
        v.extend_from_slice(b"data");
        v.extend_from_slice(&data_decl.to_le_bytes());
        v.extend_from_slice(data);
        v
    };
    let cases = [
        ("cut.wav", wav(2, 16, 400, &[0u8; 100])),
        ("mono.wav", wav(1, 16, 100, &[0u8; 100])),
        ("odd.wav", wav(2, 16, 102, &[0u8; 102])),
        ("eight_bit.wav", wav(2, 8, 100, &[0u8; 100])),
        ("garbage.wav", b"this is not a wav file at all".to_vec()),
    ];
    for (name, bytes) in cases {
        let p = dir.path().join(name);
        std::fs::write(&p, bytes).expect("wav");
        assert_user_error(&cellnav(&["info", p.to_str().expect("utf8")]), name, name);
    }
}
