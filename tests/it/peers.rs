//! Helpers the link and process tests share: a base-link `pr` line from a track row, a peer's close
//! seen from the other end, a child's peak memory.

use std::io::Read;
use std::net::TcpStream;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::{self, JoinHandle};
use std::time::{Duration, Instant};

/// A `pr` line of the base link (no newline) from a `track` CSV row.
pub(crate) fn pr_json(csv_row: &str) -> String {
    let v: Vec<&str> = csv_row.split(',').collect();
    format!(
        "{{\"type\":\"pr\",\"t_s\":{},\"pci\":{},\"sfn\":{},\"frame_start_sample\":{},\"pseudorange_m\":{},\
         \"doppler_hz\":{},\"cn0_dbhz\":{},\"locked\":{},\"sigma_m\":{}}}",
        v[0],
        v[1],
        v[2],
        v[3],
        v[4],
        v[5],
        v[6],
        v[7] == "1",
        v[8]
    )
}

/// When the peer closed `s` (a read gave 0 or an error other than a timeout), if it did within
/// `within`: the seconds it took.
pub(crate) fn closed_within(mut s: TcpStream, within: Duration) -> Option<f64> {
    let t = Instant::now();
    s.set_read_timeout(Some(Duration::from_millis(100)))
        .expect("timeout");
    let mut buf = vec![0u8; 1 << 16];
    while t.elapsed() < within {
        match s.read(&mut buf) {
            Ok(0) => return Some(t.elapsed().as_secs_f64()),
            Ok(_) => {}
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            Err(_) => return Some(t.elapsed().as_secs_f64()),
        }
    }
    None
}

/// The largest VmHWM (peak resident set) of process `pid`, kB, polled every 20 ms until it exits
/// or `stop`.
pub(crate) fn peak_rss_kb(pid: u32, stop: Arc<AtomicBool>) -> JoinHandle<u64> {
    thread::spawn(move || {
        let mut peak = 0u64;
        while !stop.load(Ordering::Relaxed) {
            let Ok(s) = std::fs::read_to_string(format!("/proc/{pid}/status")) else {
                break;
            };
            if let Some(kb) = s
                .lines()
                .find_map(|l| l.strip_prefix("VmHWM:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
            {
                peak = peak.max(kb);
            }
            thread::sleep(Duration::from_millis(20));
        }
        peak
    })
}
