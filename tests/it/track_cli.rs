//! `cellnav track` on bad or empty input (issue 4): cells given in `--cells` that are not in the
//! capture are reported as not found, never invented; a capture with no cells gives an empty CSV with
//! its header and a warning.

use std::path::Path;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_cellnav"))
}

const HEADER: &str =
    "t_s,pci,sfn,frame_start_sample,pseudorange_m,doppler_hz,cn0_dbhz,locked,sigma_m";

fn synth(out: &Path, snr_db: &str) {
    let st = bin()
        .arg("synth")
        .arg("--out")
        .arg(out)
        .args([
            "--cell",
            "pci=1,n_rb=6",
            "--duration-ms",
            "100",
            "--seed",
            "4",
        ])
        .args(["--snr-db", snr_db])
        .output()
        .expect("runs");
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
}

fn track(cap: &Path, cells: Option<&Path>, out: &Path) -> std::process::Output {
    let mut c = bin();
    c.arg("track").arg(cap).arg("--out").arg(out);
    if let Some(p) = cells {
        c.arg("--cells").arg(p);
    }
    c.output().expect("runs")
}

#[test]
fn cell_not_in_capture_reported_not_found_and_never_invented() {
    let dir = tempfile::tempdir().expect("tempdir");
    let cap = dir.path().join("one");
    synth(&cap, "10");
    let meta = dir.path().join("one.sigmf-meta");
    let acq = bin()
        .arg("acquire")
        .arg(&meta)
        .arg("--json")
        .output()
        .expect("runs");
    assert!(
        acq.status.success(),
        "{}",
        String::from_utf8_lossy(&acq.stderr)
    );
    let mut json: serde_json::Value = serde_json::from_slice(&acq.stdout).expect("acquire JSON");
    let cells = json["cells"].as_array_mut().expect("cells");
    assert_eq!(cells.len(), 1, "{cells:?}");
    // A cell that is not there: PCI 333 (another N_ID_2 and N_ID_1) at the real cell's timing.
    let mut ghost = cells[0].clone();
    ghost["pci"] = 333.into();
    ghost["n_id_1"] = 111.into();
    ghost["n_id_2"] = 0.into();
    cells.push(ghost);
    let cells_path = dir.path().join("cells.json");
    std::fs::write(&cells_path, serde_json::to_vec(&json).expect("json")).expect("write");
    let csv_path = dir.path().join("pr.csv");
    let st = track(&meta, Some(&cells_path), &csv_path);
    let err = String::from_utf8_lossy(&st.stderr);
    assert!(st.status.success(), "{err}");
    assert!(err.contains("PCI 333 not found"), "stderr: {err}");
    assert!(!err.contains("PCI 1 not found"), "stderr: {err}");
    let csv = std::fs::read_to_string(&csv_path).expect("csv");
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    assert_eq!(csv.lines().next(), Some(HEADER));
    assert!(
        rows.iter().all(|r| r.split(',').nth(1) == Some("1")),
        "{csv}"
    );
    assert!(rows.len() >= 5, "{csv}");
}

#[test]
fn capture_without_cells_gives_header_only_and_a_warning() {
    let dir = tempfile::tempdir().expect("tempdir");
    let cap = dir.path().join("none");
    // -40 dB per RE: even 100 ms of PSS integration leaves the cell under the noise.
    synth(&cap, "-40");
    let csv_path = dir.path().join("pr.csv");
    let st = track(&dir.path().join("none.sigmf-meta"), None, &csv_path);
    let err = String::from_utf8_lossy(&st.stderr);
    assert!(st.status.success(), "{err}");
    assert!(err.contains("no cell to track"), "stderr: {err}");
    let csv = std::fs::read_to_string(&csv_path).expect("csv");
    assert_eq!(csv.trim_end(), HEADER);
}
