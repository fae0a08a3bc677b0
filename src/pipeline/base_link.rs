//! The base link's wire format: JSON lines from `cellnav base` to `cellnav stream --base tcp://...`.
//!
//! Lines, each one JSON object with a `type`:
//! `{"type":"hello","version":1,"position":[x,y,z],"clock_m":C}` first (the surveyed ENU position and
//! c*dt_base in metres), then `{"type":"pr",...}` rows with the `track` CSV's fields, `{"type":"progress",
//! "t_s":T}` meaning "no row before T follows", `{"type":"alive"}` after a second without any other
//! line, and `{"type":"end"}` when the base's source ended.
//! A subscriber that connects late gets the hello and the last [`BACKLOG_S`] of rows first.
//! [`publish`] is the base's listener: it serves every subscriber without ever waiting for one.
//! With a key, each subscriber first sends a subscribe line and every line it gets is sealed for
//! its connection (super::base_auth; docs/security.md).

use super::base_auth::{self, LinkKey, NONCE_BYTES};
use crossbeam_channel::{Receiver, RecvTimeoutError};
use navigator::track::TrackRow;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::io::{ErrorKind, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Protocol version in the hello line.
pub const VERSION: u32 = 1;
/// History kept for late subscribers, s: one SFN period (10.24 s), the longest a UAV row can be
/// behind a base row and still pair with it (navigator::track::SFN_PERIOD_S).
pub const BACKLOG_S: f64 = navigator::track::SFN_PERIOD_S;
/// A subscriber that has lines waiting and takes no byte of them for this long is dropped: 2 s is
/// 200 frames of rows, and a subscriber that far behind cannot navigate in real time anyway.
pub const WRITE_TIMEOUT: Duration = Duration::from_secs(2);
/// A line at least this often, so that subscribers can tell a busy base from a dead link.
pub const ALIVE_EVERY: Duration = Duration::from_secs(1);
/// Subscribers served at once; more are refused (each costs a socket and its kernel buffers).
pub const MAX_SUBSCRIBERS: usize = 64;
/// Kernel send buffer of a subscriber's socket, bytes (Linux doubles it for its bookkeeping). With
/// the subscriber's own receive buffer (~150 kB on loopback, measured) this is what a subscriber
/// that stopped reading absorbs before [`WRITE_TIMEOUT`] can see it: at the default (up to 4 MiB)
/// that would be minutes of lines, and as many MiB of kernel memory per silent subscriber.
const SUBSCRIBER_SNDBUF: usize = 32 * 1024;
/// How often the publisher retries the subscribers whose kernel buffers were full, ms: well under a
/// frame (10 ms), so that a subscriber that reads again gets its lines without delay.
const POLL_MS: u64 = 5;
/// Bytes of a subscriber's first misbehaviour quoted in the log line.
const QUOTE_BYTES: usize = 40;
/// A keyed base drops a subscriber that has not sent its subscribe line within this: a UAV sends
/// it right after connecting; one without a key never does (it gets the plain `auth_required`).
pub const SUBSCRIBE_TIMEOUT: Duration = Duration::from_secs(2);
/// Longest subscribe line, bytes (it is ~80).
const MAX_SUBSCRIBE_BYTES: usize = 256;

/// Where a subscriber of a keyed base is in the handshake.
enum Handshake {
    /// Unauthenticated base: nothing to do.
    Plain,
    /// Waiting for the subscribe line since then (bytes of it so far).
    Waiting { since: Instant, got: Vec<u8> },
    /// Subscribed: its nonce, and the sequence number of its next line.
    Sealed { nonce: [u8; NONCE_BYTES], seq: u64 },
}

/// One line of the base link.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum BaseLine {
    Hello {
        version: u32,
        position: [f64; 3],
        clock_m: f64,
    },
    Pr {
        t_s: f64,
        pci: u16,
        sfn: u16,
        frame_start_sample: f64,
        pseudorange_m: f64,
        doppler_hz: f64,
        cn0_dbhz: f64,
        locked: bool,
        sigma_m: f64,
    },
    Progress {
        t_s: f64,
    },
    /// Sent when nothing else was for a second (the base may be acquiring): the link is alive.
    Alive,
    End,
    /// A keyed base's first line, before the subscriber's subscribe line: "this link is
    /// authenticated" (base_auth). Plain, so that a UAV without a key can say what is wrong.
    AuthRequired {
        version: u32,
    },
}

impl BaseLine {
    pub fn from_row(r: &TrackRow) -> Self {
        BaseLine::Pr {
            t_s: r.t_s,
            pci: r.pci,
            sfn: r.sfn,
            frame_start_sample: r.frame_start_sample,
            pseudorange_m: r.pseudorange_m,
            doppler_hz: r.doppler_hz,
            cn0_dbhz: r.cn0_dbhz,
            locked: r.locked,
            sigma_m: r.sigma_m,
        }
    }

    /// The row of a `pr` line.
    pub fn row(&self) -> Option<TrackRow> {
        match *self {
            BaseLine::Pr {
                t_s,
                pci,
                sfn,
                frame_start_sample,
                pseudorange_m,
                doppler_hz,
                cn0_dbhz,
                locked,
                sigma_m,
            } => Some(TrackRow {
                t_s,
                pci,
                sfn,
                frame_start_sample,
                pseudorange_m,
                doppler_hz,
                cn0_dbhz,
                locked,
                sigma_m,
            }),
            _ => None,
        }
    }

    /// The line as sent (no newline).
    pub fn to_line(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }

    /// Parses one received line; the error says what is wrong with it.
    pub fn parse(line: &str) -> Result<Self, String> {
        let b: BaseLine = serde_json::from_str(line.trim()).map_err(|e| e.to_string())?;
        let finite = match &b {
            BaseLine::Hello {
                position, clock_m, ..
            } => position.iter().all(|v| v.is_finite()) && clock_m.is_finite(),
            BaseLine::Pr {
                t_s, pseudorange_m, ..
            } => t_s.is_finite() && pseudorange_m.is_finite(),
            BaseLine::Progress { t_s } => !t_s.is_nan(),
            BaseLine::Alive | BaseLine::End | BaseLine::AuthRequired { .. } => true,
        };
        if !finite {
            return Err("non-finite number".into());
        }
        Ok(b)
    }
}

/// One subscriber: its socket (non-blocking), the lines of its own (the hello, alive lines) not yet
/// written, and where it is in the shared line log.
struct Subscriber {
    sock: TcpStream,
    peer: String,
    own: Vec<u8>,
    /// Sequence number of the next log line to write, and the bytes of it already written.
    next: u64,
    partial: usize,
    /// The last time the subscriber took a byte, or had nothing waiting.
    progress: Instant,
    hs: Handshake,
}

/// Why a subscriber is dropped (the log line says it).
enum Fault {
    Closed,
    Sent(Vec<u8>),
    TooSlow { waiting: usize },
    Behind,
    Io(std::io::Error),
    NoSubscribe,
    BadSubscribe(String),
}

impl std::fmt::Display for Fault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Fault::Closed => write!(f, "closed the link"),
            Fault::Sent(b) => write!(
                f,
                "sent {}{} bytes ({:?}); a subscriber sends nothing",
                b.len(),
                if b.len() >= QUOTE_BYTES { "+" } else { "" },
                String::from_utf8_lossy(&b[..b.len().min(QUOTE_BYTES)])
            ),
            Fault::TooSlow { waiting } => write!(
                f,
                "took no byte for {:.1} s with {waiting} lines waiting (too slow, or not reading)",
                WRITE_TIMEOUT.as_secs_f64()
            ),
            Fault::Behind => write!(f, "fell more than {BACKLOG_S} s behind"),
            Fault::NoSubscribe => write!(
                f,
                "sent no subscribe line within {:.1} s (this base needs a key: stream \
                 --base-key-file)",
                SUBSCRIBE_TIMEOUT.as_secs_f64()
            ),
            Fault::BadSubscribe(why) => write!(f, "bad subscribe line: {why}"),
            Fault::Io(e) => write!(f, "{e}"),
        }
    }
}

/// The lines published so far, back to [`BACKLOG_S`] before the newest: each subscriber reads them
/// at its own pace, so memory does not grow with the number of subscribers or their slowness.
struct Log {
    lines: VecDeque<(f64, Arc<[u8]>)>,
    first: u64,
    newest_t: f64,
}

impl Log {
    fn end(&self) -> u64 {
        self.first + self.lines.len() as u64
    }

    fn push(&mut self, line: String) {
        let t = serde_json::from_str::<serde_json::Value>(&line)
            .ok()
            .and_then(|v| v.get("t_s").and_then(serde_json::Value::as_f64))
            .filter(|t| t.is_finite());
        // A line without a time (the end) stays as long as the lines around it.
        let t = t.unwrap_or(self.newest_t);
        self.newest_t = self.newest_t.max(t);
        let mut bytes = line.into_bytes();
        bytes.push(b'\n');
        self.lines.push_back((t, bytes.into()));
        while self
            .lines
            .front()
            .is_some_and(|l| l.0 < self.newest_t - BACKLOG_S)
        {
            self.lines.pop_front();
            self.first += 1;
        }
    }

    fn get(&self, seq: u64) -> Option<&[u8]> {
        self.entry(seq).map(|l| &l.1[..])
    }

    fn entry(&self, seq: u64) -> Option<&(f64, Arc<[u8]>)> {
        let i = usize::try_from(seq.checked_sub(self.first)?).ok()?;
        self.lines.get(i)
    }
}

/// `line` (with its newline) sealed for a subscriber, with its newline.
fn sealed(key: &LinkKey, nonce: &[u8; NONCE_BYTES], seq: u64, t: f64, line: &[u8]) -> Vec<u8> {
    let text = String::from_utf8_lossy(line);
    let mut out = base_auth::seal(key, nonce, seq, Some(t), text.trim_end()).into_bytes();
    out.push(b'\n');
    out
}

impl Subscriber {
    /// Writes what the kernel takes without waiting; Err: drop it.
    fn write(&mut self, log: &Log, key: Option<&LinkKey>, now: Instant) -> Result<(), Fault> {
        if let Handshake::Waiting { since, .. } = self.hs {
            if now.duration_since(since) >= SUBSCRIBE_TIMEOUT {
                return Err(Fault::NoSubscribe);
            }
        }
        if self.next < log.first {
            return Err(Fault::Behind);
        }
        loop {
            if let (Handshake::Sealed { nonce, seq }, Some(key)) = (&mut self.hs, key) {
                // One sealed line at a time in `own`: the MAC binds it to this connection.
                if self.own.is_empty() {
                    if let Some((t, l)) = log.entry(self.next) {
                        self.own = sealed(key, nonce, *seq, *t, l);
                        *seq += 1;
                        self.next += 1;
                    }
                }
            }
            let waiting_hs = matches!(self.hs, Handshake::Waiting { .. });
            let pending: &[u8] = if !self.own.is_empty() {
                &self.own
            } else if waiting_hs || key.is_some() {
                // Nothing before the subscribe line; sealed lines go through `own`.
                self.progress = now;
                return Ok(());
            } else if let Some(l) = log.get(self.next) {
                &l[self.partial..]
            } else {
                self.progress = now;
                return Ok(());
            };
            match self.sock.write(pending) {
                Ok(0) => return Err(Fault::Closed),
                Ok(n) => {
                    self.progress = now;
                    if !self.own.is_empty() {
                        self.own.drain(..n);
                    } else if n == pending.len() {
                        self.next += 1;
                        self.partial = 0;
                    } else {
                        self.partial += n;
                    }
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => return Err(Fault::Io(e)),
            }
        }
        if now.duration_since(self.progress) >= WRITE_TIMEOUT {
            let waiting = usize::try_from(log.end() - self.next).unwrap_or(usize::MAX);
            return Err(Fault::TooSlow { waiting });
        }
        Ok(())
    }

    /// A subscriber sends nothing: any byte from it is a fault, and so is its end of the link.
    fn check_input(&mut self, log: &Log, hello: &str, key: Option<&LinkKey>) -> Result<(), Fault> {
        if let (Handshake::Waiting { got, .. }, Some(key)) = (&mut self.hs, key) {
            let mut buf = [0u8; MAX_SUBSCRIBE_BYTES];
            let room = MAX_SUBSCRIBE_BYTES + 1 - got.len();
            match self.sock.read(&mut buf[..room.min(MAX_SUBSCRIBE_BYTES)]) {
                Ok(0) => return Err(Fault::Closed),
                Ok(n) => got.extend_from_slice(&buf[..n]),
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::Interrupted) => {
                    return Ok(())
                }
                Err(e) => return Err(Fault::Io(e)),
            }
            let Some(i) = got.iter().position(|&b| b == b'\n') else {
                if got.len() > MAX_SUBSCRIBE_BYTES {
                    return Err(Fault::Sent(std::mem::take(got)));
                }
                return Ok(());
            };
            if i + 1 < got.len() {
                // A subscriber sends its subscribe line and nothing after it.
                return Err(Fault::Sent(got[i + 1..].to_vec()));
            }
            let nonce = base_auth::parse_subscribe(&String::from_utf8_lossy(&got[..i]))
                .map_err(Fault::BadSubscribe)?;
            let t = log.newest_t;
            let h = sealed(key, &nonce, 0, t, hello.as_bytes());
            self.own.extend_from_slice(&h);
            self.next = log.first;
            self.partial = 0;
            self.hs = Handshake::Sealed { nonce, seq: 1 };
            return Ok(());
        }
        let mut buf = [0u8; QUOTE_BYTES];
        match self.sock.read(&mut buf) {
            Ok(0) => Err(Fault::Closed),
            Ok(n) => Err(Fault::Sent(buf[..n].to_vec())),
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::Interrupted) => Ok(()),
            Err(e) => Err(Fault::Io(e)),
        }
    }

    fn caught_up(&self, log: &Log) -> bool {
        self.own.is_empty()
            && self.next == log.end()
            && !matches!(self.hs, Handshake::Waiting { .. })
    }

    /// Queues the alive line (sealed for a keyed subscriber).
    fn alive(&mut self, log: &Log, key: Option<&LinkKey>) {
        let alive = format!("{}\n", BaseLine::Alive.to_line());
        match (&mut self.hs, key) {
            (Handshake::Sealed { nonce, seq }, Some(key)) => {
                let l = sealed(key, nonce, *seq, log.newest_t, alive.as_bytes());
                *seq += 1;
                self.own.extend_from_slice(&l);
            }
            _ => self.own.extend_from_slice(alive.as_bytes()),
        }
    }
}

/// The base's listener: sends the lines from `rx` to every subscriber, keeps the backlog for late
/// ones, accepts newcomers; returns `linger` after the end line, or when `stop` is set.
///
/// Nothing a subscriber does holds the others back: sockets are non-blocking, every subscriber
/// reads the one shared log at its own pace, and one that sends anything, takes no byte for
/// [`WRITE_TIMEOUT`] or falls out of the backlog is dropped with a log line. With `key`, a
/// subscriber must first send its subscribe line (within [`SUBSCRIBE_TIMEOUT`]), and gets every
/// line sealed for its connection.
pub fn publish(
    listener: TcpListener,
    hello: &str,
    rx: &Receiver<String>,
    linger: Duration,
    stop: &AtomicBool,
    key: Option<&LinkKey>,
) {
    let mut subs: Vec<Subscriber> = Vec::new();
    let mut log = Log {
        lines: VecDeque::new(),
        first: 0,
        newest_t: f64::NEG_INFINITY,
    };
    let mut ended_at: Option<Instant> = None;
    let mut last_line = Instant::now();
    if let Err(e) = listener.set_nonblocking(true) {
        tracing::error!("base: listener: {e}");
        return;
    }
    let hello_line = format!("{hello}\n");
    let hello = hello_line.clone().into_bytes();
    let notice = format!(
        "{}\n",
        BaseLine::AuthRequired {
            version: base_auth::AUTH_VERSION
        }
        .to_line()
    );
    loop {
        let now = Instant::now();
        accept_all(&listener, &mut subs, &log, now, key, (&hello, &notice));
        if ended_at.is_some_and(|t| t.elapsed() >= linger) || stop.load(Ordering::Relaxed) {
            break;
        }
        match rx.recv_timeout(Duration::from_millis(POLL_MS)) {
            Ok(line) => {
                if line.contains("\"end\"") {
                    ended_at = Some(Instant::now());
                }
                log.push(line);
                last_line = Instant::now();
                for line in rx.try_iter() {
                    if line.contains("\"end\"") {
                        ended_at = Some(Instant::now());
                    }
                    log.push(line);
                }
            }
            Err(RecvTimeoutError::Timeout) => {
                if last_line.elapsed() >= ALIVE_EVERY {
                    for s in subs.iter_mut().filter(|s| s.caught_up(&log)) {
                        s.alive(&log, key);
                    }
                    last_line = Instant::now();
                }
            }
            Err(RecvTimeoutError::Disconnected) => {
                ended_at.get_or_insert_with(Instant::now);
                std::thread::sleep(Duration::from_millis(POLL_MS));
            }
        }
        let now = Instant::now();
        subs.retain_mut(|s| {
            match s
                .check_input(&log, &hello_line, key)
                .and_then(|()| s.write(&log, key, now))
            {
                Ok(()) => true,
                Err(Fault::Closed) => {
                    tracing::info!("base: subscriber {} left", s.peer);
                    false
                }
                Err(why) => {
                    tracing::warn!("base: subscriber {} dropped: {why}", s.peer);
                    false
                }
            }
        });
    }
    // Give every subscriber what it can still take without waiting.
    let now = Instant::now();
    for s in &mut subs {
        let _ = s.write(&log, key, now);
        let _ = s.sock.flush();
    }
}

/// Takes every connection waiting on the listener (up to [`MAX_SUBSCRIBERS`]): a plain link sends its
/// hello first, a keyed one its `auth_required` notice, and waits for the subscribe line.
fn accept_all(
    listener: &TcpListener,
    subs: &mut Vec<Subscriber>,
    log: &Log,
    now: Instant,
    key: Option<&LinkKey>,
    (hello, notice): (&[u8], &str),
) {
    loop {
        match listener.accept() {
            Ok((sock, peer)) => {
                if subs.len() >= MAX_SUBSCRIBERS {
                    tracing::warn!(
                        "base: subscriber {peer} refused: {MAX_SUBSCRIBERS} already served"
                    );
                    continue;
                }
                if let Err(e) = sock.set_nonblocking(true) {
                    tracing::warn!("base: subscriber {peer} dropped: {e}");
                    continue;
                }
                let _ = sock.set_nodelay(true);
                #[cfg(unix)]
                let _ = rustix::net::sockopt::set_socket_send_buffer_size(&sock, SUBSCRIBER_SNDBUF);
                tracing::info!("base: subscriber {peer}");
                let (own, hs) = match key {
                    None => (hello.to_vec(), Handshake::Plain),
                    Some(_) => (
                        notice.as_bytes().to_vec(),
                        Handshake::Waiting {
                            since: now,
                            got: Vec::new(),
                        },
                    ),
                };
                subs.push(Subscriber {
                    sock,
                    peer: peer.to_string(),
                    own,
                    next: log.first,
                    partial: 0,
                    progress: now,
                    hs,
                });
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => break,
            Err(e) => {
                // Per-connection failures (reset before accept, out of descriptors): go on.
                tracing::warn!("base: accept: {e}");
                break;
            }
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // Tests may unwrap (project rules).
mod tests {
    use super::*;

    #[test]
    fn rows_round_trip_exactly() {
        let r = TrackRow {
            t_s: 1_796_126_400.012_345_6,
            pci: 17,
            sfn: 1023,
            frame_start_sample: 12_345.678_9,
            pseudorange_m: -1_234_567.891_234_5,
            doppler_hz: -12.5,
            cn0_dbhz: 61.25,
            locked: true,
            sigma_m: 0.123,
        };
        let line = BaseLine::from_row(&r).to_line();
        assert_eq!(BaseLine::parse(&line).unwrap().row(), Some(r));
    }

    #[test]
    fn garbage_and_unknown_fields_are_rejected_with_a_reason() {
        assert!(BaseLine::parse("not json").is_err());
        assert!(BaseLine::parse(r#"{"type":"progress","t_s":1,"extra":2}"#).is_err());
        assert!(BaseLine::parse(r#"{"type":"launch"}"#).is_err());
        assert_eq!(BaseLine::parse(r#"{"type":"end"}"#).unwrap(), BaseLine::End);
    }
}
