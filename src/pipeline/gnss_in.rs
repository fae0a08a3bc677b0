//! The live GNSS stage: bytes from the receiver's link in, fixes in the local frame out (NMEA 0183,
//! gpsd JSON or MAVLink), with what was malformed counted and the fixes' latency measured; and the
//! transports it reads (UDP, TCP, serial, FIFO) with a read timeout, so that a stop is noticed.

use super::gnss_tcp::{TcpCounts, TcpSource};
use crate::flight::gnss_spec::GnssSpec;
use crate::flight::gpsd::{GpsdCounts, GpsdParser};
use crate::flight::link::{is_timeout, Link, LinkSpec};
use crate::flight::mavlink_in::{self, Framer, FramerCounts};
use crate::flight::mavlink_sign::SigningKey;
use crate::{Error, Result};
use geodesy::EnuFrame;
use navigator::ekf::GnssFix;
use navigator::nmea::{NmeaCounts, NmeaParser};
use std::io::Read;
use std::net::{TcpStream, ToSocketAddrs, UdpSocket};
use std::time::Duration;

/// Read timeout of the transports: how soon a stop is noticed, ms.
pub const READ_TIMEOUT_MS: u64 = 200;
/// Longest line kept while waiting for its end, bytes (NMEA allows 82; gpsd's SKY can be a few kB).
const MAX_LINE: usize = 16_384;
/// Connecting to a TCP or gpsd source gives up after this, s.
const CONNECT_TIMEOUT_S: u64 = 5;

/// What a live GNSS source saw.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct GnssInCounts {
    pub nmea: NmeaCounts,
    pub gpsd: GpsdCounts,
    pub mavlink: FramerCounts,
    pub fixes: u64,
    /// Lines longer than any sentence, dropped.
    pub overlong_lines: u64,
    /// Bytes dropped because their peer was over its rate (`link_bounds::GNSS_MAX_BYTES_PER_S`).
    pub over_rate_bytes: u64,
    /// A TCP or gpsd source: connections lost, dropped for silence, and dialled again.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tcp: Option<TcpCounts>,
}

/// A fix as it arrived: the fix, its satellites, and its latency (host clock at reception minus the
/// fix's UTC time, s: the receiver's output delay plus the link's, if the host clock is on UTC).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LiveFix {
    pub fix: GnssFix,
    pub satellites: Option<u8>,
    pub latency_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Format {
    Nmea,
    Gpsd,
    Mavlink,
}

/// The parsing stage.
#[derive(Debug)]
pub struct GnssReader {
    format: Format,
    frame: EnuFrame,
    nmea: NmeaParser,
    gpsd: GpsdParser,
    framer: Framer,
    line: Vec<u8>,
    overlong: bool,
    fixes: u64,
    overlong_lines: u64,
    over_rate_bytes: u64,
}

/// The stage's configuration.
#[derive(Debug, Clone)]
pub struct GnssConfig {
    pub spec: GnssSpec,
    pub frame: EnuFrame,
    /// UNIX s of 00:00 UTC of the stream's start day: the date of GGAs before the first RMC.
    pub start_day: Option<i64>,
    /// MAVLink sources: pass on only frames signed with this key (MAVLink 2 signing).
    pub key: Option<SigningKey>,
}

impl GnssReader {
    pub fn new(cfg: &GnssConfig) -> Result<Self> {
        let format = match cfg.spec {
            GnssSpec::Gpsd(_) => Format::Gpsd,
            GnssSpec::MavlinkUdpIn(_) => Format::Mavlink,
            GnssSpec::File(_) => {
                return Err(Error::Invalid(
                    "--gnss: a file is read at start, not by the live reader".into(),
                ))
            }
            _ => Format::Nmea,
        };
        if cfg.key.is_some() && format != Format::Mavlink {
            return Err(Error::Invalid(
                "--mavlink-key-file checks signed MAVLink: the --gnss source is not mavlink:udpin:"
                    .into(),
            ));
        }
        Ok(GnssReader {
            format,
            frame: cfg.frame,
            nmea: NmeaParser::new(cfg.start_day),
            gpsd: GpsdParser::new(),
            framer: cfg.key.clone().map_or_else(Framer::new, Framer::with_key),
            line: Vec::new(),
            overlong: false,
            fixes: 0,
            overlong_lines: 0,
            over_rate_bytes: 0,
        })
    }

    pub fn counts(&self) -> GnssInCounts {
        GnssInCounts {
            nmea: self.nmea.counts,
            gpsd: self.gpsd.counts,
            mavlink: self.framer.counts,
            fixes: self.fixes,
            overlong_lines: self.overlong_lines,
            over_rate_bytes: self.over_rate_bytes,
            tcp: None,
        }
    }

    /// Forgets a partial line (its connection was lost: the next bytes start a new stream).
    pub fn restart_line(&mut self) {
        self.line.clear();
        self.overlong = false;
    }

    /// Counts `n` bytes dropped before parsing because their peer was over its rate.
    pub fn count_over_rate(&mut self, n: usize) {
        self.over_rate_bytes += n as u64;
    }

    fn line_fix(&mut self, line: &str, host_t_s: f64) -> Option<LiveFix> {
        let (t, pos, sh, sv, sats) = match self.format {
            Format::Nmea => {
                let f = self.nmea.push_line(line)?;
                (f.t_s, f.pos, f.sigma_h_m, f.sigma_v_m, f.satellites)
            }
            Format::Gpsd => {
                let f = self.gpsd.push_line(line)?;
                (f.t_s, f.pos, f.sigma_h_m, f.sigma_v_m, f.satellites)
            }
            Format::Mavlink => return None,
        };
        Some(LiveFix {
            fix: GnssFix {
                t_s: t,
                pos_m: self.frame.to_enu(pos),
                sigma_h_m: sh,
                sigma_v_m: sv,
            },
            satellites: sats,
            latency_s: host_t_s - t,
        })
    }

    /// Bytes that arrived at host time `host_t_s` (UNIX s); returns the fixes they complete.
    pub fn process(&mut self, bytes: &[u8], host_t_s: f64) -> Vec<LiveFix> {
        let mut out = Vec::new();
        if self.format == Format::Mavlink {
            for (_, m) in self.framer.push(bytes, host_t_s) {
                if let Some(f) = mavlink_in::gnss_fix(&m, &self.frame, host_t_s) {
                    out.push(LiveFix {
                        fix: f.fix,
                        satellites: f.satellites,
                        latency_s: host_t_s - f.fix.t_s,
                    });
                }
            }
        } else {
            for &b in bytes {
                if b == b'\n' || b == b'\r' {
                    if !self.overlong && !self.line.is_empty() {
                        let line = String::from_utf8_lossy(&self.line).into_owned();
                        out.extend(self.line_fix(&line, host_t_s));
                    }
                    self.line.clear();
                    self.overlong = false;
                } else if self.line.len() < MAX_LINE {
                    self.line.push(b);
                } else if !self.overlong {
                    self.overlong = true;
                    self.overlong_lines += 1;
                }
            }
        }
        self.fixes += out.len() as u64;
        out
    }
}

/// A live GNSS transport, read with a timeout.
#[derive(Debug)]
pub enum Transport {
    /// A UDP socket and the sender of the last datagram read.
    Udp(UdpSocket, Option<std::net::SocketAddr>),
    /// An NMEA server or gpsd, dialled again when lost or silent.
    Tcp(TcpSource),
    File(std::fs::File),
    Link(Link),
}

fn connect(hp: &str, what: &str) -> Result<TcpStream> {
    let addr = hp
        .to_socket_addrs()
        .map_err(|e| Error::Invalid(format!("--gnss {what}{hp}: {e}")))?
        .next()
        .ok_or_else(|| Error::Invalid(format!("--gnss {what}{hp}: no address")))?;
    TcpStream::connect_timeout(&addr, Duration::from_secs(CONNECT_TIMEOUT_S))
        .map_err(|e| Error::Invalid(format!("--gnss {what}{hp}: cannot connect: {e}")))
}

impl Transport {
    /// Opens the source (errors are one line naming it).
    pub fn open(spec: &GnssSpec) -> Result<Self> {
        let read_timeout = Duration::from_millis(READ_TIMEOUT_MS);
        let timeout = Some(read_timeout);
        let io = |what: String| move |e: std::io::Error| Error::io(what.clone(), e);
        match spec {
            GnssSpec::Udp(hp) => {
                let sock = UdpSocket::bind(hp.as_str()).map_err(|e| {
                    Error::Invalid(format!("--gnss udp://{hp}: cannot listen there: {e}"))
                })?;
                sock.set_read_timeout(timeout)
                    .map_err(io(format!("udp://{hp}")))?;
                Ok(Transport::Udp(sock, None))
            }
            GnssSpec::Tcp(hp) => Ok(Transport::Tcp(
                TcpSource::new(connect(hp, "tcp://")?, hp, false, read_timeout)
                    .map_err(io(format!("tcp://{hp}")))?,
            )),
            GnssSpec::Gpsd(hp) => Ok(Transport::Tcp(
                TcpSource::new(connect(hp, "gpsd://")?, hp, true, read_timeout)
                    .map_err(io(format!("gpsd://{hp}")))?,
            )),
            GnssSpec::Serial { device, baud } => {
                let f = crate::flight::link::open_serial(
                    device,
                    *baud,
                    Duration::from_millis(READ_TIMEOUT_MS),
                )
                .map_err(|e| {
                    Error::Invalid(format!(
                        "--gnss serial:{}:{baud}: cannot open: {e}",
                        device.display()
                    ))
                })?;
                Ok(Transport::File(f))
            }
            GnssSpec::Fifo(p) => Ok(Transport::File(open_fifo(p)?)),
            GnssSpec::MavlinkUdpIn(hp) => Ok(Transport::Link(Link::open(
                &LinkSpec::UdpIn(hp.clone()),
                "--gnss mavlink:",
                Duration::from_millis(READ_TIMEOUT_MS),
            )?)),
            GnssSpec::File(p) => Err(Error::Invalid(format!(
                "--gnss {}: a file is read at start",
                p.display()
            ))),
        }
    }

    /// The sender of the bytes last read where a link has several possible peers (UDP); None on a
    /// one-peer link (TCP, serial, FIFO).
    pub fn peer(&self) -> Option<std::net::SocketAddr> {
        match self {
            Transport::Udp(_, from) => *from,
            Transport::Link(l) => l.peer_heard(),
            Transport::Tcp(_) | Transport::File(_) => None,
        }
    }

    /// What a TCP source did to stay connected (None: not a TCP source).
    pub fn tcp_counts(&self) -> Option<TcpCounts> {
        match self {
            Transport::Tcp(t) => Some(t.counts),
            _ => None,
        }
    }

    /// Whether the bytes read last came on a new connection (a partial line of the old one is void).
    pub fn take_reconnected(&mut self) -> bool {
        match self {
            Transport::Tcp(t) => t.take_reconnected(),
            _ => false,
        }
    }

    /// Bytes that came within the read timeout (empty: none). A TCP source that closes, fails or
    /// goes silent is dialled again ([`TcpSource`]); a FIFO whose writer went away is waited on, as a
    /// receiver restarts. Errors end the source (a UDP socket or serial port that fails).
    pub fn read(&mut self) -> Result<Vec<u8>> {
        let mut buf = vec![0u8; 4096];
        let r = match self {
            Transport::Udp(s, from) => s.recv_from(&mut buf).map(|(n, a)| {
                *from = Some(a);
                n
            }),
            Transport::Tcp(t) => Ok(t.read(&mut buf)),
            Transport::File(f) => f.read(&mut buf),
            Transport::Link(l) => return l.recv(),
        };
        match r {
            Ok(0) => {
                if !matches!(self, Transport::Tcp(_)) {
                    std::thread::sleep(Duration::from_millis(READ_TIMEOUT_MS / 4));
                }
                Ok(Vec::new())
            }
            Ok(n) => {
                buf.truncate(n);
                Ok(buf)
            }
            Err(e) if is_timeout(&e) => {
                if matches!(self, Transport::File(_)) {
                    std::thread::sleep(Duration::from_millis(READ_TIMEOUT_MS / 4));
                }
                Ok(Vec::new())
            }
            Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => Ok(Vec::new()),
            Err(e) => Err(Error::io("--gnss", e)),
        }
    }
}

/// Opens a FIFO without blocking for a writer (reads then return nothing until one comes).
#[cfg(unix)]
fn open_fifo(p: &std::path::Path) -> Result<std::fs::File> {
    use std::os::unix::fs::OpenOptionsExt;
    // O_NONBLOCK (0o4000 on Linux and the BSDs): open and reads return at once.
    const O_NONBLOCK: i32 = 0o4000;
    std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(O_NONBLOCK)
        .open(p)
        .map_err(|e| Error::io(p, e))
}

#[cfg(not(unix))]
fn open_fifo(p: &std::path::Path) -> Result<std::fs::File> {
    std::fs::File::open(p).map_err(|e| Error::io(p, e))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // Tests may unwrap (project rules).
mod tests {
    use super::*;
    use geodesy::Geodetic;

    fn sentence(body: &str) -> String {
        let cs = body.bytes().fold(0u8, |a, b| a ^ b);
        format!("${body}*{cs:02X}\r\n")
    }

    #[test]
    fn nmea_split_across_reads_and_garbage() {
        let frame = EnuFrame::new(Geodetic {
            lat_deg: 48.1,
            lon_deg: 11.5,
            alt_m: 500.0,
        });
        let mut r = GnssReader::new(&GnssConfig {
            spec: GnssSpec::Udp("127.0.0.1:1".into()),
            frame,
            start_day: Some(navigator::nmea::day_start(2026, 12, 19)),
            key: None,
        })
        .unwrap();
        let text = format!(
            "{}garbage\r\n{}",
            sentence("GPGGA,100000.00,4807.038,N,01131.000,E,1,09,0.8,545.4,M,46.9,M,,"),
            sentence("GPGGA,100001.00,4807.038,N,01131.000,E,1,09,0.8,545.4,M,46.9,M,,")
        );
        let (a, b) = text.as_bytes().split_at(30);
        let t0 = navigator::nmea::day_start(2026, 12, 19) as f64 + 36_000.0;
        let mut fixes = r.process(a, t0 + 0.1);
        fixes.extend(r.process(b, t0 + 1.2));
        assert_eq!(fixes.len(), 2);
        assert_eq!(fixes[0].satellites, Some(9));
        assert!((fixes[1].latency_s - 0.2).abs() < 1e-6);
        assert_eq!(r.counts().nmea.malformed, 1);
    }

    #[test]
    fn half_a_sentence_from_a_lost_connection_is_not_joined_to_the_next_one() {
        let frame = EnuFrame::new(Geodetic {
            lat_deg: 48.1,
            lon_deg: 11.5,
            alt_m: 500.0,
        });
        let mut r = GnssReader::new(&GnssConfig {
            spec: GnssSpec::Tcp("127.0.0.1:1".into()),
            frame,
            start_day: Some(navigator::nmea::day_start(2026, 12, 19)),
            key: None,
        })
        .unwrap();
        let t0 = navigator::nmea::day_start(2026, 12, 19) as f64 + 36_000.0;
        let good = sentence("GPGGA,100001.00,4807.038,N,01131.000,E,1,09,0.8,545.4,M,46.9,M,,");
        assert!(r.process(b"$GPGGA,100000.00,4807.0", t0).is_empty());
        r.restart_line();
        let fixes = r.process(good.as_bytes(), t0 + 1.1);
        assert_eq!(fixes.len(), 1);
        assert_eq!(r.counts().nmea.malformed, 0);
        assert_eq!(r.counts().nmea.bad_checksum, 0);
    }
}
