//! Live GNSS into `cellnav stream`: NMEA 0183 sent over UDP while the stream runs gives the same
//! solution as offline `navigate` on the same sentences read from a file (within 1 cm at every epoch);
//! a sentence with a bad checksum and a line of junk in the stream are counted and skipped. Signed
//! MAVLink GNSS (pymavlink signs): with the key, an attacker's unsigned, wrong-key, replayed and
//! altered frames are refused and counted, and the solution is the one without them.

use crate::common;
// The same two towers, UAV, base and captures as the TCP stream tests (one flight, two GNSS inputs).
use crate::stream_tcp::{assert_same, dist, offline, read_nav, synth, BASE, TOWERS, UAV};
use std::path::Path;
use std::process::Command;

const ORIGIN: &str = "52.0116,4.3571,45";

fn sentence(body: &str) -> String {
    let cs = body.bytes().fold(0u8, |a, b| a ^ b);
    format!("${body}*{cs:02X}\r\n")
}

fn ddmm(a: f64, deg_digits: usize) -> String {
    let d = a.abs().floor();
    format!(
        "{:0w$}{:07.4}",
        d as u32,
        (a.abs() - d) * 60.0,
        w = deg_digits
    )
}

/// Fixes at 10 Hz over the capture near (102, 48, 41), as a receiver would send them: RMC, GGA, GST.
fn nmea(t0: f64) -> String {
    let frame = geodesy::EnuFrame::new(geodesy::Geodetic {
        lat_deg: 52.0116,
        lon_deg: 4.3571,
        alt_m: 45.0,
    });
    let mut s = String::new();
    for k in 0..3 {
        let t = t0 + 0.1 * f64::from(k);
        let g = frame.to_geodetic([102.0 + f64::from(k), 48.0, 41.0]);
        let n = geodesy::geoid::undulation_m(g.lat_deg, g.lon_deg);
        let tod = t.rem_euclid(86_400.0);
        let hms = format!(
            "{:02}{:02}{:05.2}",
            (tod / 3600.0) as u32,
            (tod / 60.0) as u32 % 60,
            tod % 60.0
        );
        let ll = format!("{},N,{},E", ddmm(g.lat_deg, 2), ddmm(g.lon_deg, 3));
        s += &sentence(&format!("GPRMC,{hms},A,{ll},0.0,0.0,011226,,,A"));
        s += &sentence(&format!(
            "GPGGA,{hms},{ll},1,09,0.9,{:.2},M,{n:.2},M,,",
            g.alt_m - n
        ));
        s += &sentence(&format!("GPGST,{hms},,2.0,1.5,0.0,1.8,1.9,3.0"));
    }
    s
}

fn exe() -> &'static str {
    env!("CARGO_BIN_EXE_cellnav")
}

/// Writes the GNSS fix and the towers; returns the common navigate/stream options.
fn fixtures(d: &Path) -> Vec<String> {
    let t0 = 1_796_126_400.0; // DATETIME
    std::fs::write(d.join("gnss.nmea"), nmea(t0)).expect("write");
    let mut towers = String::from("pci,x_m,y_m,z_m\n");
    for (pci, t) in TOWERS {
        towers += &format!("{pci},{},{},{}\n", t[0], t[1], t[2]);
    }
    std::fs::write(d.join("towers.csv"), towers).expect("write");
    vec![
        "--origin".into(),
        ORIGIN.into(),
        "--towers".into(),
        d.join("towers.csv").display().to_string(),
    ]
}

#[test]
fn nmea_over_udp_equals_offline_navigate() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    synth(d, "uav", UAV, 5, 300);
    synth(d, "base", BASE, 6, 300);
    let common = fixtures(d);
    let mut off_args = common.clone();
    off_args.extend([
        "--gnss".to_string(),
        d.join("gnss.nmea").display().to_string(),
    ]);
    let off = offline(d, &off_args);
    let port = std::net::UdpSocket::bind("127.0.0.1:0")
        .expect("bind")
        .local_addr()
        .expect("addr")
        .port();
    let mut child = Command::new(exe())
        .arg("stream")
        .args(["--source", &d.join("uav.sigmf-meta").display().to_string()])
        .args(&common)
        .args(["--gnss", &format!("udp://127.0.0.1:{port}")])
        .args(["--base", &d.join("base.sigmf-meta").display().to_string()])
        .args(["--base-position", "0,0,10"])
        .args(["--out", &d.join("nav.csv").display().to_string()])
        .spawn()
        .expect("spawns");
    // The receiver sends its sentences again and again, with a corrupted one and junk between, until
    // the stream ends (it cannot know when the stream's port opened).
    let text = std::fs::read_to_string(d.join("gnss.nmea")).expect("nmea");
    let mut bad = sentence("GPGGA,120000.00,5200.000,N,00400.000,E,1,09,0.9,1.0,M,43.0,M,,");
    bad.replace_range(bad.len() - 4..bad.len() - 2, "00");
    let sock = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
    let t = std::time::Instant::now();
    let status = loop {
        for line in text.lines() {
            let _ = sock.send_to(format!("{line}\r\n").as_bytes(), ("127.0.0.1", port));
        }
        let _ = sock.send_to(bad.as_bytes(), ("127.0.0.1", port));
        let _ = sock.send_to(b"\x00\xffjunk\r\n", ("127.0.0.1", port));
        if let Some(s) = child.try_wait().expect("wait") {
            break s;
        }
        assert!(t.elapsed().as_secs() < 300, "stream did not end");
        std::thread::sleep(std::time::Duration::from_millis(50));
    };
    assert!(status.success(), "stream failed");
    assert_same(&off, &read_nav(&d.join("nav.csv")), "NMEA over UDP");
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(d.join("nav.summary.json")).expect("summary"),
    )
    .expect("json");
    let g = &summary["gnss_live"];
    println!("{g}");
    assert!(
        g["input"]["nmea"]["bad_checksum"].as_u64().expect("count") >= 1,
        "{g}"
    );
    assert!(
        g["input"]["nmea"]["malformed"].as_u64().expect("count") >= 1,
        "{g}"
    );
    assert!(g["watch"]["fixes"].as_u64().expect("fixes") >= 3, "{g}");
    assert!(g["watch"]["latency_max_s"].is_number(), "{g}");
}

/// One `stream` run on the captures with GPS_RAW_INT from pymavlink over MAVLink (`key`: our key file;
/// `attack`: the sender adds the attacker's frames). Returns the navigation rows, the summary's
/// `gnss_live`, and what the sender sent.
fn mavlink_stream(
    py: &Path,
    d: &Path,
    common: &[String],
    key: Option<&Path>,
    attack: bool,
    out: &str,
    extra: &[String],
) -> (Vec<Vec<f64>>, serde_json::Value, serde_json::Value) {
    use std::process::Stdio;
    let port = common::pyenv::free_udp_port();
    let hash = |p: &str| {
        let o = Command::new(py)
            .args([
                "-c",
                "import hashlib,sys; print(hashlib.sha256(sys.argv[1].encode()).hexdigest())",
                p,
            ])
            .output()
            .expect("python");
        String::from_utf8_lossy(&o.stdout).trim().to_string()
    };
    let mut sender = Command::new(py)
        .arg(common::pyenv::script("mavlink_gnss_send.py"))
        .arg(port.to_string())
        .args([hash(PASSPHRASE), hash("the attacker's own passphrase")])
        .arg("1796126400")
        .args(["52.0116", "4.3571", "45"])
        .arg(if attack { "1" } else { "0" })
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("sender");
    let mut cmd = Command::new(exe());
    cmd.arg("stream")
        .args(["--source", &d.join("uav.sigmf-meta").display().to_string()])
        .args(common)
        .args(["--gnss", &format!("mavlink:udpin:127.0.0.1:{port}")])
        .args(["--base", &d.join("base.sigmf-meta").display().to_string()])
        .args(["--base-position", "0,0,10"])
        .args(["--out", &d.join(out).display().to_string()])
        .args(extra);
    if let Some(k) = key {
        cmd.args(["--mavlink-key-file", &k.display().to_string()]);
    }
    let stream = cmd.output().expect("stream");
    drop(sender.stdin.take());
    let sent = sender.wait_with_output().expect("sender");
    assert!(
        stream.status.success(),
        "stream: {}",
        String::from_utf8_lossy(&stream.stderr)
    );
    let sent: serde_json::Value =
        serde_json::from_slice(&sent.stdout).expect("the sender's counts");
    let stem = out.trim_end_matches(".csv");
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(d.join(format!("{stem}.summary.json"))).expect("summary"),
    )
    .expect("json");
    let mut g = summary["gnss_live"].clone();
    g["mavlink_out"] = summary["mavlink"].clone();
    g["pipeline"] = summary["pipeline"].clone();
    (read_nav(&d.join(out)), g, sent)
}

const PASSPHRASE: &str = "correct horse battery staple";

#[test]
fn signed_mavlink_gnss_refuses_the_attackers_frames() {
    let Some(py) = common::pyenv::python() else {
        return;
    };
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    synth(d, "uav", UAV, 5, 300);
    synth(d, "base", BASE, 6, 300);
    let common = fixtures(d);
    let key = d.join("mav.key");
    std::fs::write(&key, format!("{PASSPHRASE}\n")).expect("key");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o600)).expect("chmod");
    }
    // The honest run also sends its solution to an autopilot over MAVLink, signed: pymavlink holding
    // the key verifies every frame, one holding another key none.
    let out_port = common::pyenv::free_udp_port();
    let hex = |p: &str| {
        let o = Command::new(&py)
            .args([
                "-c",
                "import hashlib,sys; print(hashlib.sha256(sys.argv[1].encode()).hexdigest())",
                p,
            ])
            .output()
            .expect("python");
        String::from_utf8_lossy(&o.stdout).trim().to_string()
    };
    let autopilot = common::pyenv::spawn_ready(
        &py,
        &[
            common::pyenv::script("mavlink_verify.py"),
            out_port.to_string(),
            hex(PASSPHRASE),
            hex("another passphrase"),
        ],
    );
    let to_autopilot = [
        "--mavlink".to_string(),
        format!("udpout:127.0.0.1:{out_port}"),
        "--mavlink-msg".into(),
        "both".into(),
    ];
    let (honest, g_honest, _) = mavlink_stream(
        &py,
        d,
        &common,
        Some(&key),
        false,
        "honest.csv",
        &to_autopilot,
    );
    let ap = common::pyenv::finish_json(autopilot);
    let n = |v: &serde_json::Value| v.as_u64().unwrap_or(0);
    let m = &g_honest["mavlink_out"];
    let frames = n(&m["gps_input"]) + n(&m["odometry"]) + n(&m["heartbeats"]);
    println!("stream -> autopilot: {m}; pymavlink {}", ap["signing"]);
    assert!(frames >= 3 && n(&m["signed"]) == frames, "{m}");
    assert_eq!(n(&ap["signing"]["same_key"]["goodsig"]), frames, "{ap}");
    assert_eq!(n(&ap["signing"]["same_key"]["badsig"]), 0, "{ap}");
    assert_eq!(
        n(&ap["accepted"]["same_key"]["GPS_INPUT"]),
        n(&m["gps_input"])
    );
    assert_eq!(n(&ap["signing"]["wrong_key"]["goodsig"]), 0, "{ap}");
    assert_eq!(n(&ap["signing"]["wrong_key"]["badsig"]), frames, "{ap}");
    let (attacked, g, sent) =
        mavlink_stream(&py, d, &common, Some(&key), true, "attacked.csv", &[]);
    println!("sent {sent}");
    println!("refused and counted: {}", g["input"]["mavlink"]);
    let s = &g["input"]["mavlink"]["signing"];
    assert!(n(&g_honest["input"]["mavlink"]["signing"]["accepted"]) >= 3);
    assert_eq!(
        n(&g_honest["input"]["mavlink"]["signing"]["bad_signature"]),
        0
    );
    // Each kind of attack was seen, refused as that kind, and nothing of it got through: every
    // frame accepted is a genuine one (at most as many as were sent), every refusal is an attack.
    assert!(
        n(&s["accepted"]) >= 3 && n(&s["accepted"]) <= n(&sent["genuine"]),
        "{s} {sent}"
    );
    assert!(
        n(&s["unsigned"]) >= 1 && n(&s["unsigned"]) <= n(&sent["unsigned"]),
        "{s}"
    );
    assert!(
        n(&s["bad_signature"]) >= 2
            && n(&s["bad_signature"]) <= n(&sent["wrong_key"]) + n(&sent["altered"]),
        "{s}"
    );
    assert!(
        n(&s["replayed"]) >= 1 && n(&s["replayed"]) <= n(&sent["replayed"]),
        "{s}"
    );
    assert_eq!(n(&s["stale"]), 0, "{s}");
    // The live figures (the stats line's `gnss refused`) are the same refusals.
    assert_eq!(
        n(&g["pipeline"]["gnss_refused"]),
        n(&s["unsigned"]) + n(&s["bad_signature"]) + n(&s["replayed"]),
        "{}",
        g["pipeline"]
    );
    assert_eq!(n(&g["input"]["mavlink"]["frames"]), n(&s["accepted"]));
    assert_eq!(
        n(&g["input"]["mavlink"]["bad_frames"]),
        0,
        "the altered frame's CRC is valid"
    );
    assert_same(&honest, &attacked, "signed MAVLink GNSS under attack");
    // The same attack without a key: the attacker's fixes are taken, and the solution moves.
    let (open, g_open, _) = mavlink_stream(&py, d, &common, None, true, "open.csv", &[]);
    assert!(g_open["input"]["mavlink"]["signing"].is_null());
    let moved = honest
        .iter()
        .zip(&open)
        .map(|(a, b)| dist([a[1], a[2], a[3]], [b[1], b[2], b[3]]))
        .fold(0.0f64, f64::max);
    println!("without the key the attacker moved the solution by up to {moved:.3} m");
    assert!(
        moved > 0.05 || honest.len() != open.len(),
        "the attack has no effect even unsigned: the test would not see one"
    );
}
