//! The TCP client source: raw interleaved samples from `host:port` (a radio's network stream, or
//! `cellnav serve`), with the documented connection policy below.
//!
//! Policy: the connection is tried every [`TcpPolicy::retry_every`] until [`TcpPolicy::connect_within`]
//! has passed (the server may still be starting), then it is an error naming the address. Once
//! connected, the peer closing is the end of the stream, and no byte for [`TcpPolicy::idle`] ends it as
//! `Idle` (logged, outputs flushed). A dropped connection is not re-dialled mid-stream: a raw stream has
//! no sample counter, so the samples lost meanwhile could not be counted and the time scale would break.

use super::bytes::ByteStream;
use super::StreamInfo;
use crate::time::Timestamp;
use crate::{Error, Result};
use std::net::{TcpStream, ToSocketAddrs};
use std::time::{Duration, Instant};

/// Connection policy of the TCP source.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TcpPolicy {
    /// Keep trying to connect for this long.
    pub connect_within: Duration,
    /// Pause between connection attempts.
    pub retry_every: Duration,
    /// No byte for this long ends the stream.
    pub idle: Duration,
}

impl Default for TcpPolicy {
    fn default() -> Self {
        TcpPolicy {
            // 10 s: a radio server or `cellnav serve` started at the same moment is up long before.
            connect_within: Duration::from_secs(10),
            retry_every: Duration::from_millis(100),
            // 5 s: a live radio sends continuously; a real-time replay has no pauses at all.
            idle: Duration::from_secs(5),
        }
    }
}

/// Connects to `hostport` under `policy` and returns the stream of samples described by `info`
/// (sample 0 at `start`, or at the host clock when the first byte arrives).
pub fn connect(
    hostport: &str,
    info: StreamInfo,
    start: Option<Timestamp>,
    policy: &TcpPolicy,
) -> Result<ByteStream<TcpStream>> {
    let name = format!("tcp://{hostport}");
    let addrs: Vec<_> = hostport
        .to_socket_addrs()
        .map_err(|e| Error::io(&name, e))?
        .collect();
    let t0 = Instant::now();
    let stream = loop {
        let mut last_err = None;
        let mut got = None;
        for a in &addrs {
            match TcpStream::connect_timeout(a, policy.retry_every.max(Duration::from_millis(100)))
            {
                Ok(s) => {
                    got = Some(s);
                    break;
                }
                Err(e) => last_err = Some(e),
            }
        }
        if let Some(s) = got {
            break s;
        }
        if t0.elapsed() >= policy.connect_within {
            let e = last_err.unwrap_or_else(|| std::io::Error::other("no address"));
            return Err(Error::io(
                &name,
                std::io::Error::new(
                    e.kind(),
                    format!(
                        "could not connect within {:.1} s: {e}",
                        policy.connect_within.as_secs_f64()
                    ),
                ),
            ));
        }
        std::thread::sleep(policy.retry_every);
    };
    stream
        .set_read_timeout(Some(policy.idle))
        .map_err(|e| Error::io(&name, e))?;
    // Latency over throughput: small writes from the peer are not held back on our side either.
    let _ = stream.set_nodelay(true);
    tracing::info!("{name}: connected");
    Ok(ByteStream::new(
        stream,
        StreamInfo { name, ..info },
        start,
        Some(policy.idle.as_secs_f64()),
    ))
}
