//! `cellnav serve`: plays a capture as a raw sample stream over TCP, the test double for a radio:
//! the whole capture once per client, each client on its own thread, at real-time pace with
//! `--realtime`. A client that sends anything, or takes no byte for 2 s, is dropped with a log line.
//!
//! It prints `listening on ADDR` on stdout (with `--listen 127.0.0.1:0` the port the system chose), and
//! the `stream` options that describe the stream on stderr. It exits 0 after `--clients` clients.

use anyhow::Context;
use receiver::iq::{self, encode, CaptureReader, Datatype, RawOptions};
use std::io::{ErrorKind, Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Samples per write: 1 ms at 30.72 Msps; small enough that real-time pacing is smooth.
const WRITE_SAMPLES: usize = 1 << 15;
/// A client that takes no byte for this long is dropped: its own `stream` source gives up after
/// 5 s without data (receiver::source::TcpPolicy), and a radio does not wait either.
const WRITE_TIMEOUT: Duration = Duration::from_secs(2);
/// Bytes of a client's input quoted in the log line.
const QUOTE_BYTES: usize = 40;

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
    /// Serve this many clients (each on its own, at once if they come together), then exit.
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
    let info = iq::open(&a.capture, raw.as_ref())?.info().clone();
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
    std::thread::scope(|s| -> anyhow::Result<()> {
        let mut clients = Vec::new();
        for client in 1..=a.clients {
            let (sock, peer) = listener.accept().context("accept")?;
            tracing::info!("{name}: client {client} from {peer}");
            let reader = iq::open(&a.capture, raw.as_ref())?;
            let c = Client {
                name: &name,
                peer: peer.to_string(),
                wire,
                realtime: a.realtime,
                sample_rate: info.sample_rate,
            };
            clients.push(s.spawn(move || c.serve(reader, sock)));
        }
        for h in clients {
            match h.join() {
                Ok(r) => r?,
                Err(_) => anyhow::bail!("{name}: a client thread panicked"),
            }
        }
        Ok(())
    })?;
    Ok(())
}

/// One client, served on its own thread with its own reader: a client that does not read, or
/// misbehaves, never delays another.
struct Client<'a> {
    name: &'a str,
    peer: String,
    wire: Datatype,
    realtime: bool,
    sample_rate: f64,
}

impl Client<'_> {
    fn serve(&self, mut reader: CaptureReader, mut sock: TcpStream) -> anyhow::Result<()> {
        let (name, peer) = (self.name, &self.peer);
        let _ = sock.set_nodelay(true);
        let _ = sock.set_write_timeout(Some(WRITE_TIMEOUT));
        let sent_garbage = AtomicBool::new(false);
        std::thread::scope(|s| -> anyhow::Result<()> {
            // A sample stream is one-way: anything the client sends ends its connection.
            if let Ok(mut input) = sock.try_clone() {
                let flag = &sent_garbage;
                s.spawn(move || {
                    let mut buf = [0u8; QUOTE_BYTES];
                    if let Ok(n @ 1..) = input.read(&mut buf) {
                        flag.store(true, Ordering::Relaxed);
                        tracing::warn!(
                            "{name}: client {peer} sent {n} bytes ({:?}); a sample stream is one-way: dropped",
                            String::from_utf8_lossy(&buf[..n])
                        );
                        let _ = input.shutdown(Shutdown::Both);
                    }
                });
            }
            let r = self.play(&mut reader, &mut sock, &sent_garbage);
            // Also ends the watcher's read.
            let _ = sock.shutdown(Shutdown::Both);
            r
        })
    }

    fn play(
        &self,
        reader: &mut CaptureReader,
        sock: &mut TcpStream,
        sent_garbage: &AtomicBool,
    ) -> anyhow::Result<()> {
        let (name, peer) = (self.name, &self.peer);
        let t0 = Instant::now();
        let mut sent = 0u64;
        let mut bytes = Vec::with_capacity(WRITE_SAMPLES * self.wire.bytes_per_sample());
        let mut behind_max = 0.0f64;
        while let Some(ch) = reader.next_chunk(WRITE_SAMPLES)? {
            if self.realtime {
                let due = Duration::from_secs_f64(sent as f64 / self.sample_rate);
                let now = t0.elapsed();
                if due > now {
                    std::thread::sleep(due - now);
                } else {
                    behind_max = behind_max.max((now - due).as_secs_f64());
                }
            }
            bytes.clear();
            encode(self.wire, &ch.samples, &mut bytes);
            if let Err(e) = sock.write_all(&bytes) {
                if sent_garbage.load(Ordering::Relaxed) {
                    // Logged by the watcher.
                } else if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) {
                    tracing::warn!(
                        "{name}: client {peer} took no byte for {:.1} s after {sent} samples: dropped",
                        WRITE_TIMEOUT.as_secs_f64()
                    );
                } else {
                    tracing::warn!("{name}: client {peer} went away after {sent} samples: {e}");
                }
                return Ok(());
            }
            sent += ch.samples.len() as u64;
        }
        tracing::info!(
            "{name}: sent {sent} samples to {peer} in {:.2} s{}",
            t0.elapsed().as_secs_f64(),
            if self.realtime {
                format!(" (at most {:.1} ms behind real time)", behind_max * 1e3)
            } else {
                String::new()
            }
        );
        Ok(())
    }
}
