//! Bad input to `cellnav stream`: an unknown source scheme, and hostile TCP peers (a partial sample,
//! garbage, silence). Each must give a clear log line and a clean end (exit 0), or exit 2 with a one-line
//! error for a user mistake; never a hang or a panic.

use std::io::Write;
use std::net::TcpListener;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

fn stream(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_cellnav"))
        .arg("stream")
        .args(args)
        .output()
        .expect("runs")
}

/// Runs `stream --source tcp://...` against a one-shot server that does `serve` to the connection.
fn against_peer(
    format: &str,
    serve: impl FnOnce(std::net::TcpStream) + Send + 'static,
) -> (Output, f64) {
    let l = TcpListener::bind("127.0.0.1:0").expect("binds");
    let addr = l.local_addr().expect("addr");
    let h = std::thread::spawn(move || {
        let (s, _) = l.accept().expect("accepts");
        serve(s);
    });
    let t = Instant::now();
    let out = stream(&[
        "--source",
        &format!("tcp://{addr}"),
        "--format",
        format,
        "--rate",
        "1920000",
        "--quiet",
    ]);
    let wall = t.elapsed().as_secs_f64();
    h.join().expect("server thread");
    (out, wall)
}

#[test]
fn unknown_source_scheme_exits_2_listing_the_schemes() {
    let out = stream(&["--source", "udp://127.0.0.1:5000"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("unknown scheme \"udp\""), "{err}");
    assert!(
        err.contains("tcp://HOST:PORT") && err.contains("uhd:ARGS"),
        "{err}"
    );
    assert_eq!(
        err.lines().filter(|l| l.starts_with("error:")).count(),
        1,
        "{err}"
    );
}

#[test]
fn a_raw_stream_without_format_and_rate_is_a_one_line_error() {
    let out = stream(&["--source", "-"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("--format") && err.contains("--rate"), "{err}");
}

#[test]
fn a_peer_that_ends_inside_a_sample_ends_the_stream_cleanly_with_a_log_line() {
    let (out, _) = against_peer("sc16", |mut s| {
        // 1000 whole sc16 samples and 3 stray bytes.
        s.write_all(&vec![0u8; 4003]).expect("writes");
    });
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("3 stray bytes dropped"), "{err}");
    assert!(err.contains("too short to search"), "{err}");
}

#[test]
fn a_peer_sending_garbage_ends_cleanly_with_nothing_tracked() {
    let (out, _) = against_peer("fc32", |mut s| {
        // 400 kB of bytes that are no LTE signal (many are NaN/Inf as fc32).
        let mut x = 0x1234_5678u32;
        let bytes: Vec<u8> = (0..400_000)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 17;
                x ^= x << 5;
                (x >> 24) as u8
            })
            .collect();
        s.write_all(&bytes).expect("writes");
    });
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("no cell to track"), "{err}");
}

#[test]
fn a_silent_peer_ends_the_stream_after_the_idle_timeout() {
    let (out, wall) = against_peer("sc16", |s| {
        std::thread::sleep(Duration::from_secs(7));
        drop(s);
    });
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("no data for 5.0 s"), "{err}");
    assert!(
        wall < 6.9,
        "took {wall} s: waited for the peer instead of the idle timeout"
    );
}

#[test]
fn ctrl_c_flushes_the_outputs_and_exits_130() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let cap = d.join("cap");
    let out = Command::new(env!("CARGO_BIN_EXE_cellnav"))
        .args(["synth", "--out", &cap.display().to_string()])
        .args([
            "--cell",
            "pci=101,n_rb=6,delay=3.5",
            "--rate",
            "1.92e6",
            "--snr-db",
            "20",
        ])
        .args(["--duration-ms", "6000", "--seed", "3", "--freq", "1955e6"])
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "synth: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut serve = Command::new(env!("CARGO_BIN_EXE_cellnav"))
        .args([
            "serve",
            &cap.display().to_string(),
            "--listen",
            "127.0.0.1:0",
            "--realtime",
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("spawns");
    let mut line = String::new();
    std::io::BufRead::read_line(
        &mut std::io::BufReader::new(serve.stdout.take().expect("stdout")),
        &mut line,
    )
    .expect("reads");
    let addr = line.trim().trim_start_matches("listening on ").to_string();
    let pr = d.join("pr.csv");
    let child = Command::new(env!("CARGO_BIN_EXE_cellnav"))
        .args([
            "stream",
            "--source",
            &format!("tcp://{addr}"),
            "--format",
            "sc16",
        ])
        .args(["--rate", "1920000", "--freq", "1955e6", "--quiet"])
        .args(["--out-pr", &pr.display().to_string()])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawns");
    std::thread::sleep(Duration::from_secs(4));
    let t = Instant::now();
    let st = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .expect("kill runs");
    assert!(st.success());
    let out = child.wait_with_output().expect("waits");
    let _ = serve.kill();
    let _ = serve.wait();
    let err = String::from_utf8_lossy(&out.stderr);
    // 130 = 128 + SIGINT, after the outputs are flushed (README "Exit codes").
    assert_eq!(out.status.code(), Some(130), "{err}");
    assert!(
        t.elapsed() < Duration::from_secs(3),
        "took {:?} to stop",
        t.elapsed()
    );
    assert!(err.contains("stopped: flushing"), "{err}");
    let text = std::fs::read_to_string(&pr).expect("pr.csv");
    assert!(text.ends_with('\n'), "last row cut");
    let rows = text.lines().count() - 1;
    // About 4 s minus the acquisition of rows of PCI 101 were read before the stop: all written.
    assert!(rows > 50, "{rows} rows flushed:\n{err}");
}
