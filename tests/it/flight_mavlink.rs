//! Flight I/O checked by independent decoders (pymavlink, pyproj in a venv that .ci/run installs):
//! what `navigate --mavlink` sends, the mission files `plan` writes, `mission upload` against a mock
//! vehicle that loses one request, and the failures (no answer, a port that cannot be opened).
#![allow(clippy::unwrap_used)] // Tests may unwrap (project rules).

use crate::common;
use common::pyenv::{finish_json, free_udp_port, python, script, spawn_ready};
use navigator::export::{gnss_csv, track_csv};
use navigator::sim::{simulate, SimConfig};
use navigator::track::TrackRow;
use std::path::Path;
use std::process::Command;

const ORIGIN: &str = "52.0116,4.3571,45";

fn exe() -> &'static str {
    env!("CARGO_BIN_EXE_cellnav")
}

/// The simulated flight's files; GNSS only over the first `gnss_until` of the flight (0..1).
fn write_flight(dir: &Path, gnss_until: f64) -> String {
    let cfg = SimConfig::paper_default(21);
    let epochs = simulate(&cfg).unwrap();
    let (t0, t1) = (epochs[0].t_s, epochs.last().unwrap().t_s);
    let gnss: Vec<_> = epochs
        .iter()
        .filter_map(|e| e.gnss)
        .filter(|g| g.t_s <= t0 + gnss_until * (t1 - t0))
        .collect();
    let uav: Vec<TrackRow> = epochs.iter().flat_map(|e| e.uav.clone()).collect();
    let base: Vec<TrackRow> = epochs.iter().flat_map(|e| e.base.clone()).collect();
    std::fs::write(dir.join("gnss.csv"), gnss_csv(&gnss)).unwrap();
    std::fs::write(dir.join("uav.csv"), track_csv(&uav)).unwrap();
    std::fs::write(dir.join("base.csv"), track_csv(&base)).unwrap();
    let mut towers = String::from("pci,x_m,y_m,z_m\n");
    for t in &cfg.towers {
        towers += &format!("{},{},{},{}\n", t.pci, t.pos_m[0], t.pos_m[1], t.pos_m[2]);
    }
    std::fs::write(dir.join("towers.csv"), towers).unwrap();
    let b = cfg.base_m;
    format!("{},{},{}", b[0], b[1], b[2])
}

fn navigate(dir: &Path, base: &str, extra: &[&str]) -> std::process::Output {
    let p = |n: &str| dir.join(n).display().to_string();
    Command::new(exe())
        .args(["navigate", "--gnss", &p("gnss.csv"), "--uav", &p("uav.csv")])
        .args(["--base", &p("base.csv"), "--base-position", base])
        .args(["--towers", &p("towers.csv"), "--out", &p("nav.csv")])
        .args(["--origin", ORIGIN])
        .args(extra)
        .output()
        .unwrap()
}

fn f(v: &serde_json::Value, k: &str) -> f64 {
    v[k].as_f64().unwrap_or_else(|| panic!("{k} in {v}"))
}

#[test]
fn navigate_mavlink_decoded_by_pymavlink() {
    let Some(py) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // GNSS over the first 40 % only: the fix type must drop once it is stale.
    let base = write_flight(d, 0.4);
    let port = free_udp_port();
    let (lat0, lon0, h0) = ("52.0116", "4.3571", "45");
    let listener = spawn_ready(
        &py,
        &[
            script("mavlink_listen.py"),
            port.to_string(),
            d.join("nav.csv").display().to_string(),
            lat0.into(),
            lon0.into(),
            h0.into(),
        ],
    );
    let to = format!("udpout:127.0.0.1:{port}");
    let out = navigate(
        d,
        &base,
        &[
            "--mavlink",
            &to,
            "--mavlink-msg",
            "both",
            "--mavlink-rate",
            "5",
        ],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let got = finish_json(listener);
    assert_eq!(got["bad"], 0, "pymavlink found bad data");
    let msgs = got["messages"].as_array().unwrap();
    let of = |t: &str| -> Vec<&serde_json::Value> {
        msgs.iter().filter(|m| m["mavpackettype"] == t).collect()
    };
    let (gps, odo, hb) = (of("GPS_INPUT"), of("ODOMETRY"), of("HEARTBEAT"));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("nav.summary.json")).unwrap())
            .unwrap();
    assert_eq!(
        summary["mavlink"]["gps_input"].as_u64().unwrap(),
        gps.len() as u64
    );
    assert!(
        gps.len() > 20 && gps.len() == odo.len(),
        "{} {}",
        gps.len(),
        odo.len()
    );
    assert!(!hb.is_empty());
    let nav = &got["nav"];
    let mut worst_deg = 0.0f64;
    let mut fix_types = Vec::new();
    for g in &gps {
        assert_eq!(g["_sys"], 1);
        let k = ((f(g, "time_usec") / 1000.0).round() as i64).to_string();
        let row = &nav[&k];
        assert!(row.is_object(), "no navigation row at {k}");
        let dlat = (f(g, "lat") * 1e-7 - f(row, "lat")).abs();
        let dlon = (f(g, "lon") * 1e-7 - f(row, "lon")).abs();
        worst_deg = worst_deg.max(dlat).max(dlon);
        // NED from ENU: north = vy, east = vx, down = -vz (f32 in the message).
        assert!((f(g, "vn") - f(row, "vy_mps")).abs() < 1e-3, "{g} {row}");
        assert!((f(g, "ve") - f(row, "vx_mps")).abs() < 1e-3);
        assert!((f(g, "vd") + f(row, "vz_mps")).abs() < 1e-3);
        // Height above mean sea level: the ellipsoidal height less 40-48 m of geoid over Delft.
        let n = f(row, "h") - f(g, "alt");
        assert!((40.0..48.0).contains(&n), "geoid separation {n}");
        // GPS week and ms of week, with the 18 leap seconds, computed here independently.
        let gps_s = f(g, "time_usec") * 1e-6 + 18.0 - 315_964_800.0;
        assert_eq!(
            g["time_week"].as_u64().unwrap(),
            (gps_s / 604_800.0).floor() as u64
        );
        let ms = ((gps_s - 604_800.0 * (gps_s / 604_800.0).floor()) * 1000.0).round() as u64;
        assert!(g["time_week_ms"].as_u64().unwrap().abs_diff(ms) <= 1);
        fix_types.push(g["fix_type"].as_u64().unwrap());
    }
    println!(
        "GPS_INPUT lat/lon vs pyproj: worst {worst_deg:.2e} deg over {} messages",
        gps.len()
    );
    assert!(worst_deg <= 1e-7, "{worst_deg}");
    for o in &odo {
        let k = ((f(o, "time_usec") / 1000.0).round() as i64).to_string();
        let row = &nav[&k];
        assert!(
            (f(o, "x") - f(row, "y_m")).abs() < 1e-2 && (f(o, "y") - f(row, "x_m")).abs() < 1e-2
        );
        assert!((f(o, "z") + f(row, "z_m")).abs() < 1e-2);
        assert!((f(o, "vx") - f(row, "vy_mps")).abs() < 1e-3);
        assert_eq!(o["frame_id"], 1, "MAV_FRAME_LOCAL_NED");
        let var_n = o["pose_covariance"][0].as_f64().unwrap();
        assert!((var_n.sqrt() - f(row, "sy_m")).abs() < 1e-2 * f(row, "sy_m").max(1.0));
    }
    // The rate: 5 Hz of data time.
    let dts: Vec<f64> = gps
        .windows(2)
        .map(|w| (f(w[1], "time_usec") - f(w[0], "time_usec")) * 1e-6)
        .collect();
    let mut sorted = dts.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    println!("GPS_INPUT period: median {median:.4} s");
    assert!((median - 0.2).abs() < 0.011, "{median}");
    // 3D fix while GNSS is used, then lower once it stopped.
    assert_eq!(fix_types[0], 3);
    assert!(fix_types.last().unwrap() < &3, "{fix_types:?}");
    assert!(fix_types.windows(2).all(|w| w[1] <= w[0]), "{fix_types:?}");
}

#[test]
fn plan_missions_read_by_pymavlink_and_uploaded_to_a_mock_vehicle() {
    let Some(py) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let map = d.join("city.json");
    std::fs::write(
        &map,
        r#"{"boxes": [{"min": [20, -30, 0], "max": [30, 30, 40]}], "origin": {"lat_deg": 52.0116, "lon_deg": 4.3571, "alt_m": 45}}"#,
    )
    .unwrap();
    std::fs::write(
        d.join("towers.csv"),
        "pci,x_m,y_m,z_m\n3,-40,0,30\n4,100,-35,25\n",
    )
    .unwrap();
    let out = d.join("plan");
    let o = Command::new(exe())
        .args(["plan", "--map", map.to_str().unwrap(), "--towers"])
        .arg(d.join("towers.csv"))
        .args([
            "--start=0,-35,10",
            "--target=90,35,10",
            "--bounds=-20,-40,0,100,40,30",
        ])
        .args(["--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["origin"]["lat_deg"], 52.0116);
    assert_eq!(summary["origin"]["h_ellipsoid_m"], 45.0);
    let wp = std::fs::read_to_string(out.join("waypoints.csv")).unwrap();
    let n_wp = wp.lines().count() - 1;
    // pymavlink's loader reads mission.waypoints: home, takeoff, speed, then every waypoint.
    let l = Command::new(&py)
        .arg(script("wpl_load.py"))
        .arg(out.join("mission.waypoints"))
        .output()
        .unwrap();
    assert!(l.status.success(), "{}", String::from_utf8_lossy(&l.stderr));
    let w: serde_json::Value = serde_json::from_slice(&l.stdout).unwrap();
    assert_eq!(w["count"].as_u64().unwrap() as usize, n_wp + 3);
    let items = w["items"].as_array().unwrap();
    assert_eq!(items[1]["command"], 22);
    assert_eq!(items[2]["command"], 178);
    let last = items.last().unwrap();
    assert_eq!(last["command"], 16);
    assert_eq!(last["frame"], 3);
    // The last waypoint is the target: 90 m east, 35 m north of the origin, 10 m above home.
    let frame = geodesy::EnuFrame::new(geodesy::Geodetic {
        lat_deg: 52.0116,
        lon_deg: 4.3571,
        alt_m: 45.0,
    });
    let wp_last: Vec<f64> = wp
        .lines()
        .last()
        .unwrap()
        .split(',')
        .skip(1)
        .map(|v| v.parse().unwrap())
        .collect();
    let g = frame.to_geodetic([wp_last[0], wp_last[1], wp_last[2]]);
    assert!((f(last, "x") - g.lat_deg).abs() < 1e-7 && (f(last, "y") - g.lon_deg).abs() < 1e-7);
    assert!((f(last, "z") - wp_last[2]).abs() < 1e-6);

    // Upload to a mock vehicle that loses the request answer of item 3 once.
    let port = free_udp_port();
    let vehicle = spawn_ready(
        &py,
        &[script("mission_vehicle.py"), port.to_string(), "3".into()],
    );
    let up = Command::new(exe())
        .args(["mission", "upload"])
        .arg(out.join("mission.plan"))
        .args([
            "--to",
            &format!("udpout:127.0.0.1:{port}"),
            "--timeout-s",
            "0.5",
        ])
        .output()
        .unwrap();
    let v = finish_json(vehicle);
    assert!(
        up.status.success(),
        "{}",
        String::from_utf8_lossy(&up.stderr)
    );
    assert_eq!(v["accepted"], true);
    assert_eq!(v["dropped"], true);
    let report: serde_json::Value = serde_json::from_slice(&up.stdout).unwrap();
    assert!(report["resends"].as_u64().unwrap() >= 1, "{report}");
    let got = v["items"].as_array().unwrap();
    // ArduPilot's layout: home at 0, then the plan's items.
    assert_eq!(got.len(), n_wp + 3);
    let g_last = got.last().unwrap();
    assert_eq!(
        g_last["x"].as_i64().unwrap(),
        (g.lat_deg * 1e7).round() as i64
    );
    assert_eq!(
        g_last["y"].as_i64().unwrap(),
        (g.lon_deg * 1e7).round() as i64
    );
}

#[test]
fn a_vehicle_that_never_answers_and_a_port_that_cannot_open() {
    // Nobody answers on this port (a bound socket that never replies).
    let sock = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let port = sock.local_addr().unwrap().port();
    let dir = tempfile::tempdir().unwrap();
    let plan = dir.path().join("m.plan");
    std::fs::write(
        &plan,
        r#"{"fileType": "Plan", "mission": {"plannedHomePosition": [52, 4, 1], "items": [
            {"type": "SimpleItem", "command": 16, "frame": 3, "params": [0, 0, 0, null, 52.0, 4.0, 10]}]}}"#,
    )
    .unwrap();
    let t = std::time::Instant::now();
    let up = Command::new(exe())
        .args(["mission", "upload"])
        .arg(&plan)
        .args([
            "--to",
            &format!("udpout:127.0.0.1:{port}"),
            "--timeout-s",
            "0.2",
            "--retries",
            "2",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&up.stderr);
    assert_eq!(up.status.code(), Some(1), "{err}");
    assert!(
        err.contains("no answer to MISSION_COUNT (3 tries)"),
        "{err}"
    );
    assert!(t.elapsed().as_secs_f64() < 10.0);
    let mut buf = [0u8; 300];
    let (n, _) = sock.recv_from(&mut buf).unwrap();
    assert_eq!(buf[0], 0xFD, "MAVLink 2 frame ({n} bytes)");

    // A serial port that does not exist: one line, exit 2, before any work.
    let d = dir.path();
    let base = write_flight(d, 1.0);
    let out = navigate(d, &base, &["--mavlink", "serial:/nonexistent/ttyS9:57600"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("cannot open"), "{err}");
    // A bad upload target and a bad plan are bad input.
    let bad = Command::new(exe())
        .args(["mission", "upload"])
        .arg(d.join("nav.csv"))
        .args(["--to", "udpout:127.0.0.1:1"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
}

/// A key file holding `text`, readable by its owner only.
fn key_file(dir: &Path, name: &str, text: &str, mode: u32) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(mode)).unwrap();
    }
    #[cfg(not(unix))]
    let _ = mode;
    p.display().to_string()
}

/// SHA-256 of a passphrase, as MAVProxy's `signing setup` makes the key, computed by Python's hashlib.
fn key_hex(py: &Path, passphrase: &str) -> String {
    let o = Command::new(py)
        .args([
            "-c",
            "import hashlib,sys; print(hashlib.sha256(sys.argv[1].encode()).hexdigest())",
            passphrase,
        ])
        .output()
        .unwrap();
    assert!(o.status.success());
    String::from_utf8(o.stdout).unwrap().trim().to_string()
}

const PASSPHRASE: &str = "correct horse battery staple";

#[test]
fn navigate_signed_frames_verified_by_pymavlink() {
    let Some(py) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let base = write_flight(d, 0.4);
    let key = key_file(d, "mav.key", &format!("{PASSPHRASE}\n"), 0o600);
    let port = free_udp_port();
    let listener = spawn_ready(
        &py,
        &[
            script("mavlink_verify.py"),
            port.to_string(),
            key_hex(&py, PASSPHRASE),
            key_hex(&py, "another passphrase, not ours"),
        ],
    );
    let before = (std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_secs_f64()
        - 1_420_070_400.0)
        * 1e5;
    let to = format!("udpout:127.0.0.1:{port}");
    let out = navigate(
        d,
        &base,
        &[
            "--mavlink",
            &to,
            "--mavlink-msg",
            "both",
            "--mavlink-rate",
            "10",
            "--mavlink-key-file",
            &key,
            "--mavlink-link-id",
            "7",
        ],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let got = finish_json(listener);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("nav.summary.json")).unwrap())
            .unwrap();
    let sent = &summary["mavlink"];
    let n = |v: &serde_json::Value| v.as_u64().unwrap_or(0);
    let (gps, odo, hb) = (
        n(&sent["gps_input"]),
        n(&sent["odometry"]),
        n(&sent["heartbeats"]),
    );
    assert_eq!(n(&sent["signed"]), gps + odo + hb, "{sent}");
    println!(
        "sent {gps} GPS_INPUT, {odo} ODOMETRY, {hb} HEARTBEAT; pymavlink: {}",
        got["signing"]
    );
    let same = &got["accepted"]["same_key"];
    assert_eq!(n(&same["GPS_INPUT"]), gps, "{same}");
    assert_eq!(n(&same["ODOMETRY"]), odo, "{same}");
    assert_eq!(n(&same["HEARTBEAT"]), hb, "{same}");
    assert!(gps > 50 && hb > 5, "{sent}");
    let s = &got["signing"]["same_key"];
    assert_eq!(n(&s["goodsig"]), gps + odo + hb, "{s}");
    assert_eq!((n(&s["badsig"]), n(&s["unsigned"])), (0, 0), "{s}");
    // Another key: pymavlink refuses every frame.
    let wrong = &got["accepted"]["wrong_key"];
    for t in ["GPS_INPUT", "ODOMETRY", "HEARTBEAT"] {
        assert_eq!(n(&wrong[t]), 0, "{wrong}");
    }
    assert_eq!(
        n(&got["signing"]["wrong_key"]["badsig"]),
        gps + odo + hb,
        "{}",
        got["signing"]
    );
    // The bytes: all signed, our link id, timestamps strictly rising from the wall clock (UTC).
    let frames = got["frames"].as_array().unwrap();
    assert_eq!(frames.len() as u64, gps + odo + hb);
    let ts: Vec<u64> = frames
        .iter()
        .map(|f| {
            assert_eq!(f["link_id"], 7, "{f}");
            n(&f["timestamp"])
        })
        .collect();
    assert!(ts.windows(2).all(|w| w[1] > w[0]), "timestamps not rising");
    assert!(ts[0] as f64 >= before.floor(), "{} < {before}", ts[0]);
}

#[test]
fn mission_upload_signed_to_a_signing_vehicle() {
    let Some(py) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let plan = d.join("m.plan");
    std::fs::write(
        &plan,
        r#"{"fileType": "Plan", "mission": {"plannedHomePosition": [52, 4, 1], "items": [
            {"type": "SimpleItem", "command": 16, "frame": 3, "params": [0, 0, 0, null, 52.0, 4.0, 10]},
            {"type": "SimpleItem", "command": 16, "frame": 3, "params": [0, 0, 0, null, 52.001, 4.0, 10]}]}}"#,
    )
    .unwrap();
    let key = key_file(d, "mav.key", PASSPHRASE, 0o600);
    let wrong = key_file(d, "other.key", "another passphrase, not ours", 0o600);
    let upload = |port: u16, key: Option<&str>| {
        let mut c = Command::new(exe());
        c.args(["mission", "upload"]).arg(&plan).args([
            "--to",
            &format!("udpout:127.0.0.1:{port}"),
            "--timeout-s",
            "0.3",
            "--retries",
            "2",
        ]);
        if let Some(k) = key {
            c.args(["--mavlink-key-file", k]);
        }
        c.output().unwrap()
    };
    // Same key on both ends: accepted, every reply verified, the vehicle saw only good signatures.
    let port = free_udp_port();
    let vehicle = spawn_ready(
        &py,
        &[
            script("mission_vehicle.py"),
            port.to_string(),
            "1".into(),
            key_hex(&py, PASSPHRASE),
        ],
    );
    let up = upload(port, Some(&key));
    let v = finish_json(vehicle);
    assert!(
        up.status.success(),
        "{}",
        String::from_utf8_lossy(&up.stderr)
    );
    assert_eq!(v["accepted"], true);
    assert_eq!(v["signing"]["badsig"], 0, "{v}");
    assert!(v["signing"]["goodsig"].as_u64().unwrap() >= 4, "{v}");
    let report: serde_json::Value = serde_json::from_slice(&up.stdout).unwrap();
    let s = &report["signing"];
    println!("signed upload: {report}; vehicle {}", v["signing"]);
    assert!(s["accepted"].as_u64().unwrap() >= 4, "{report}");
    assert_eq!(s["bad_signature"], 0, "{report}");

    // The vehicle answers unsigned (no signing set up): every reply is refused, the upload fails
    // and says why.
    let port = free_udp_port();
    let vehicle = spawn_ready(
        &py,
        &[
            script("mission_vehicle.py"),
            port.to_string(),
            "99".into(),
            "".into(),
            "4".into(),
        ],
    );
    let up = upload(port, Some(&key));
    let _ = finish_json(vehicle);
    let err = String::from_utf8_lossy(&up.stderr);
    assert_eq!(up.status.code(), Some(1), "{err}");
    assert!(err.contains("unsigned") && err.contains("refused"), "{err}");

    // Another key on our side: the vehicle refuses our frames and signs with its own, which we
    // refuse as badly signed.
    let port = free_udp_port();
    let vehicle = spawn_ready(
        &py,
        &[
            script("mission_vehicle.py"),
            port.to_string(),
            "99".into(),
            key_hex(&py, PASSPHRASE),
            "4".into(),
        ],
    );
    let up = upload(port, Some(&wrong));
    let v = finish_json(vehicle);
    let err = String::from_utf8_lossy(&up.stderr);
    assert_eq!(up.status.code(), Some(1), "{err}");
    assert_eq!(v["count"], serde_json::Value::Null, "{v}");
    assert!(v["signing"]["badsig"].as_u64().unwrap() >= 1, "{v}");
}

#[test]
fn bad_mavlink_key_files_are_one_line_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let base = write_flight(d, 1.0);
    let hex64 = "ab".repeat(32);
    let cases = [
        (d.join("missing.key").display().to_string(), "missing.key"),
        (key_file(d, "empty.key", "\n", 0o600), "empty"),
        (key_file(d, "open.key", PASSPHRASE, 0o644), "world-readable"),
        (key_file(d, "short.key", "secret", 0o600), "too short"),
        (
            key_file(d, "hex.key", &format!("hex:{}", &hex64[..62]), 0o600),
            "64 hex digits",
        ),
        (
            key_file(d, "two.key", &format!("{PASSPHRASE}\nsecond line\n"), 0o600),
            "one line",
        ),
    ];
    let to = format!("udpout:127.0.0.1:{}", free_udp_port());
    for (path, why) in &cases {
        let runs = [
            navigate(
                d,
                &base,
                &["--mavlink", &to, "--mavlink-key-file", path.as_str()],
            ),
            Command::new(exe())
                .args(["mission", "upload", "/nonexistent.plan", "--to", &to])
                .args(["--mavlink-key-file", path.as_str()])
                .output()
                .unwrap(),
            Command::new(exe())
                .args(["stream", "--source", "/nonexistent.sigmf-meta"])
                .args(["--mavlink-key-file", path.as_str()])
                .output()
                .unwrap(),
        ];
        for out in runs {
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(2), "{path}: {err}");
            assert_eq!(err.trim().lines().count(), 1, "{err}");
            assert!(
                err.contains("--mavlink-key-file") && err.contains(why),
                "{why}: {err}"
            );
        }
    }
    // A good key, but nothing to sign.
    let good = key_file(d, "good.key", &format!("hex:{hex64}\n"), 0o600);
    let out = navigate(d, &base, &["--mavlink-key-file", &good]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("give --mavlink"), "{err}");
}
