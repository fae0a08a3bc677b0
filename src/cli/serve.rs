//! `cellnav serve`: plays a capture as a raw sample stream over TCP, the test double for a radio:
//! one client at a time, the whole capture once per client, at real-time pace with `--realtime`.
//!
//! It prints `listening on ADDR` on stdout (with `--listen 127.0.0.1:0` the port the system chose), and
//! the `stream` options that describe the stream on stderr. It exits 0 after `--clients` clients.

use anyhow::Context;
use receiver::iq::{self, encode, Datatype, RawOptions};
use std::io::Write;
use std::net::{SocketAddr, TcpListener};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Samples per write: 1 ms at 30.72 Msps; small enough that real-time pacing is smooth.
const WRITE_SAMPLES: usize = 1 << 15;

/// Arguments of `cellnav serve`.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Example:\n  cellnav serve uav.sigmf-meta --listen 127.0.0.1:5555 --realtime --format sc16 &\n  \
    cellnav stream --source tcp://127.0.0.1:5555 --format sc16 --rate 7680000 --out-pr pr.csv"
)]
pub struct Args {
    /// The capture to play (SigMF or WAV; a raw file with --in-format and --in-rate).
    pub capture: PathBuf,
    /// Address to listen on (127.0.0.1 unless told otherwise; port 0: any free port).
    #[arg(long)]
    pub listen: String,
    /// Pace the samples at the capture's sample rate (else as fast as the client reads).
    #[arg(long)]
    pub realtime: bool,
    /// Wire format: sc16 or fc32 (default: sc16 for 16-bit integer captures, fc32 otherwise, lossless).
    #[arg(long)]
    pub format: Option<String>,
    /// Serve this many clients, one after the other, then exit.
    #[arg(long, default_value_t = 1)]
    pub clients: u32,
    /// Raw input captures only: their sample format.
    #[arg(long)]
    pub in_format: Option<String>,
    /// Raw input captures only: their sample rate, Hz.
    #[arg(long)]
    pub in_rate: Option<f64>,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let name = a.capture.display().to_string();
    let raw = match (&a.in_format, a.in_rate) {
        (Some(f), Some(r)) => Some(RawOptions {
            format: Datatype::parse_raw(f).with_context(|| name.clone())?,
            sample_rate: r,
            center_frequency: None,
        }),
        (None, None) => None,
        _ => anyhow::bail!("{name}: --in-format and --in-rate go together (raw captures)"),
    };
    let mut reader = iq::open(&a.capture, raw.as_ref())?;
    let info = reader.info().clone();
    let wire = match a.format.as_deref() {
        Some("sc16") => Datatype::Ci16Le,
        Some("fc32") => Datatype::Cf32Le,
        Some(f) => anyhow::bail!("--format {f:?}: serve sends sc16 or fc32"),
        None if matches!(info.datatype, Datatype::Ci16Le | Datatype::Ci16Be) => Datatype::Ci16Le,
        None => Datatype::Cf32Le,
    };
    let addr: SocketAddr = a.listen.parse().with_context(|| {
        format!(
            "--listen {:?}: expected HOST:PORT (e.g. 127.0.0.1:5555)",
            a.listen
        )
    })?;
    let listener = TcpListener::bind(addr).with_context(|| format!("--listen {addr}"))?;
    let local = listener.local_addr()?;
    println!("listening on {local}");
    std::io::stdout().flush()?;
    let fmt = if wire == Datatype::Cf32Le {
        "fc32"
    } else {
        "sc16"
    };
    let mut hint = format!(
        "{name}: serving {} samples at {} Hz as {fmt}; stream with --source tcp://{local} --format {fmt} --rate {}",
        info.samples, info.sample_rate, info.sample_rate
    );
    if let Some(f) = info.center_frequency {
        hint += &format!(" --freq {f}");
    }
    if let Some(t) = info.datetime {
        hint += &format!(" --start-time {}", t.to_rfc3339());
    }
    tracing::info!("{hint}");
    for client in 0..a.clients {
        let (mut sock, peer) = listener.accept().context("accept")?;
        let _ = sock.set_nodelay(true);
        tracing::info!("{name}: client {} from {peer}", client + 1);
        reader.seek(0)?;
        let t0 = Instant::now();
        let mut sent = 0u64;
        let mut bytes = Vec::with_capacity(WRITE_SAMPLES * wire.bytes_per_sample());
        let mut behind_max = 0.0f64;
        let mut closed = false;
        while let Some(ch) = reader.next_chunk(WRITE_SAMPLES)? {
            if a.realtime {
                let due = Duration::from_secs_f64(sent as f64 / info.sample_rate);
                let now = t0.elapsed();
                if due > now {
                    std::thread::sleep(due - now);
                } else {
                    behind_max = behind_max.max((now - due).as_secs_f64());
                }
            }
            bytes.clear();
            encode(wire, &ch.samples, &mut bytes);
            if let Err(e) = sock.write_all(&bytes) {
                tracing::warn!("{name}: client {peer} went away after {sent} samples: {e}");
                closed = true;
                break;
            }
            sent += ch.samples.len() as u64;
        }
        if !closed {
            tracing::info!(
                "{name}: sent {sent} samples to {peer} in {:.2} s{}",
                t0.elapsed().as_secs_f64(),
                if a.realtime {
                    format!(" (at most {:.1} ms behind real time)", behind_max * 1e3)
                } else {
                    String::new()
                }
            );
        }
        let _ = sock.shutdown(std::net::Shutdown::Both);
    }
    Ok(())
}
