//! A GNSS source on TCP (NMEA server or gpsd) that stays up: a connection that closes, fails or goes
//! silent is dropped and dialled again with backoff, without ever blocking its reader for long.

use super::dial;
use crate::flight::gpsd::WATCH;
use crate::flight::link::is_timeout;
use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

/// A connection that has sent nothing for this long is taken as gone, s. GNSS receivers and gpsd
/// report at 1 Hz or faster (NMEA 0183 and gpsd's TPV are once per fix), so 5 s is five missed fixes:
/// a half-open connection (the peer rebooted, a radio link dropped without a FIN) that TCP itself
/// would notice only after its keep-alive hours. The base link uses the same 5 s (`TcpPolicy::idle`).
pub const SILENT_S: f64 = 5.0;
/// Pause before the first re-dial, then doubled per failed attempt up to the maximum, s: a receiver
/// restarting takes seconds; a peer that accepts and closes at once is not dialled in a tight loop.
const REDIAL_FIRST_PAUSE_S: f64 = 0.5;
const REDIAL_MAX_PAUSE_S: f64 = 5.0;

/// What a TCP GNSS source did to stay up.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct TcpCounts {
    /// Connections made again after one was lost.
    pub redials: u64,
    /// Connections dropped because the peer sent nothing for [`SILENT_S`].
    pub silent_closes: u64,
    /// Connections the peer closed, or that failed with an error.
    pub lost: u64,
}

/// The source: connected or waiting to dial again.
#[derive(Debug)]
pub struct TcpSource {
    hostport: String,
    gpsd: bool,
    read_timeout: Duration,
    silent: Duration,
    stream: Option<TcpStream>,
    last_rx: Instant,
    next_dial: Instant,
    pause: Duration,
    reconnected: bool,
    pub counts: TcpCounts,
}

impl TcpSource {
    /// Wraps a connected stream (dialled once at start, so that a wrong address is an error there).
    /// `gpsd`: send gpsd's WATCH on every connection.
    pub fn new(
        stream: TcpStream,
        hostport: &str,
        gpsd: bool,
        read_timeout: Duration,
    ) -> std::io::Result<Self> {
        let mut s = TcpSource {
            hostport: hostport.to_string(),
            gpsd,
            read_timeout,
            silent: Duration::from_secs_f64(SILENT_S),
            stream: None,
            last_rx: Instant::now(),
            next_dial: Instant::now(),
            pause: Duration::from_secs_f64(REDIAL_FIRST_PAUSE_S),
            reconnected: false,
            counts: TcpCounts::default(),
        };
        s.attach(stream)?;
        Ok(s)
    }

    /// The same with another silence limit (tests).
    pub fn with_silence(mut self, silent: Duration) -> Self {
        self.silent = silent;
        self
    }

    fn attach(&mut self, mut stream: TcpStream) -> std::io::Result<()> {
        stream.set_read_timeout(Some(self.read_timeout))?;
        if self.gpsd {
            stream.write_all(WATCH.as_bytes())?;
        }
        self.stream = Some(stream);
        self.last_rx = Instant::now();
        Ok(())
    }

    /// Whether the bytes read since the last call come from a new connection (a partial line of the
    /// old one must not be joined to them).
    pub fn take_reconnected(&mut self) -> bool {
        std::mem::take(&mut self.reconnected)
    }

    fn drop_connection(&mut self, why: &str) {
        tracing::warn!(
            "GNSS tcp {}: {why}: dialling again (every {:.1}-{:.0} s until it answers)",
            self.hostport,
            REDIAL_FIRST_PAUSE_S,
            REDIAL_MAX_PAUSE_S
        );
        self.stream = None;
        self.pause = Duration::from_secs_f64(REDIAL_FIRST_PAUSE_S);
        self.next_dial = Instant::now() + self.pause;
    }

    /// Bytes that came within the read timeout (empty: none yet, or not connected). Never blocks
    /// for more than the read timeout plus one dial attempt (`dial::ATTEMPT_TIMEOUT`).
    pub fn read(&mut self, buf: &mut [u8]) -> usize {
        let Some(stream) = self.stream.as_mut() else {
            self.try_dial();
            return 0;
        };
        match stream.read(buf) {
            Ok(0) => {
                self.counts.lost += 1;
                self.drop_connection("the peer closed the connection");
                0
            }
            Ok(n) => {
                self.last_rx = Instant::now();
                n
            }
            Err(e) if is_timeout(&e) => {
                if self.last_rx.elapsed() >= self.silent {
                    self.counts.silent_closes += 1;
                    let why = format!("nothing for {:.1} s", self.silent.as_secs_f64());
                    self.drop_connection(&why);
                }
                0
            }
            Err(e) => {
                self.counts.lost += 1;
                self.drop_connection(&e.to_string());
                0
            }
        }
    }

    fn try_dial(&mut self) {
        let now = Instant::now();
        if now < self.next_dial {
            std::thread::sleep(
                self.read_timeout
                    .min(self.next_dial.saturating_duration_since(now)),
            );
            return;
        }
        match dial::dial_once(&self.hostport).and_then(|s| self.attach(s)) {
            Ok(()) => {
                self.counts.redials += 1;
                self.reconnected = true;
                tracing::info!("GNSS tcp {}: connected again", self.hostport);
            }
            Err(_) => {
                self.pause = (self.pause * 2).min(Duration::from_secs_f64(REDIAL_MAX_PAUSE_S));
                self.next_dial = Instant::now() + self.pause;
            }
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // Tests may unwrap (project rules).
mod tests {
    use super::*;
    use std::io::BufRead;
    use std::net::TcpListener;

    /// Reads from `src` until a line end came or `limit` passed.
    fn read_until(src: &mut TcpSource, limit: Duration) -> Vec<u8> {
        let t = Instant::now();
        let mut out = Vec::new();
        let mut buf = [0u8; 256];
        while t.elapsed() < limit {
            let n = src.read(&mut buf);
            out.extend_from_slice(&buf[..n]);
            if out.ends_with(b"\n") {
                break;
            }
        }
        out
    }

    #[test]
    fn a_silent_gpsd_connection_is_dropped_and_dialled_again_with_its_watch() {
        let l = TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = l.local_addr().unwrap().to_string();
        let server = std::thread::spawn(move || {
            let mut watches = Vec::new();
            // First connection: one line, then silence with the connection held open.
            let (mut a, _) = l.accept().unwrap();
            let mut line = String::new();
            std::io::BufReader::new(a.try_clone().unwrap())
                .read_line(&mut line)
                .unwrap();
            watches.push(line);
            a.write_all(b"{\"class\":\"VERSION\"}\n").unwrap();
            // Second connection: it must come, and say WATCH again.
            let (mut b, _) = l.accept().unwrap();
            let mut line = String::new();
            std::io::BufReader::new(b.try_clone().unwrap())
                .read_line(&mut line)
                .unwrap();
            watches.push(line);
            b.write_all(b"{\"class\":\"TPV\"}\n").unwrap();
            std::thread::sleep(Duration::from_millis(300));
            drop(a);
            watches
        });
        let s = TcpStream::connect(&addr).unwrap();
        let mut src = TcpSource::new(s, &addr, true, Duration::from_millis(20))
            .unwrap()
            .with_silence(Duration::from_millis(200));
        assert_eq!(
            read_until(&mut src, Duration::from_secs(2)),
            b"{\"class\":\"VERSION\"}\n"
        );
        assert!(!src.take_reconnected());
        // Silence: the connection is dropped after 200 ms and dialled again after the 0.5 s pause.
        let got = read_until(&mut src, Duration::from_secs(5));
        assert_eq!(got, b"{\"class\":\"TPV\"}\n");
        assert!(src.take_reconnected());
        assert_eq!(
            src.counts,
            TcpCounts {
                redials: 1,
                silent_closes: 1,
                lost: 0
            }
        );
        let watches = server.join().unwrap();
        assert_eq!(watches, vec![WATCH.to_string(), WATCH.to_string()]);
    }

    #[test]
    fn a_closed_connection_is_dialled_until_its_server_is_back() {
        let l = TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = l.local_addr().unwrap().to_string();
        let s = TcpStream::connect(&addr).unwrap();
        let (a, _) = l.accept().unwrap();
        let mut src = TcpSource::new(s, &addr, false, Duration::from_millis(20)).unwrap();
        drop(a);
        drop(l);
        // The peer closed and nobody listens any more: reads keep returning nothing, and count it.
        let mut buf = [0u8; 64];
        for _ in 0..40 {
            assert_eq!(src.read(&mut buf), 0);
        }
        assert_eq!(src.counts.lost, 1);
        assert_eq!(src.counts.redials, 0);
        // The server comes back on its port (a receiver restarted): the source finds it.
        let l = TcpListener::bind(&addr).unwrap();
        let server = std::thread::spawn(move || {
            let (mut b, _) = l.accept().unwrap();
            b.write_all(b"$GPGGA\r\n").unwrap();
            std::thread::sleep(Duration::from_millis(300));
        });
        assert_eq!(read_until(&mut src, Duration::from_secs(15)), b"$GPGGA\r\n");
        assert!(src.take_reconnected());
        assert_eq!(src.counts.redials, 1);
        server.join().unwrap();
    }
}
