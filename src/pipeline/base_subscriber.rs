//! The UAV's end of the base link: dials a `cellnav base`, re-dials it when it drops, reads bounded
//! lines, authenticates them when a key is set, and hands the accepted lines to the navigation stage.
//!
//! Every rejected line is counted by kind (`Stats::base_*`) and logged at most once a second per kind.

use super::base_auth::{self, LinkKey, Refused, ReplayGuard, Unsealed};
use super::base_link::BaseLine;
use super::dial::{self, Dialled, Retry};
use super::link_bounds::{self, LineReader, Next};
use super::stats::Stats;
use super::NavMsg;
use crate::rate_log::RateLog;
use crate::{Error, Result};
use crossbeam_channel::Sender;
use receiver::source::TcpPolicy;
use std::io::Write;
use std::net::TcpStream;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// First pause before re-dialling a base link that dropped, then doubled per failed attempt up to
/// [`BASE_REDIAL_MAX`]: a base restarting is back within a second or two, one that is down for long
/// is tried every 5 s without flooding it.
pub const BASE_REDIAL_FIRST: Duration = Duration::from_millis(100);
/// Longest pause between two re-dial attempts.
pub const BASE_REDIAL_MAX: Duration = Duration::from_secs(5);
/// A connection on which every line failed authentication for this long is reported as "the keys
/// differ" (the issue's "within a second").
const KEYS_DIFFER_AFTER: Duration = Duration::from_secs(1);

/// A base link to subscribe to.
#[derive(Debug, Clone)]
pub struct BaseSubscription {
    pub hostport: String,
    pub policy: TcpPolicy,
    /// The pre-shared key (None: the unauthenticated protocol).
    pub key: Option<LinkKey>,
    /// Replay window, s (base_auth::REPLAY_WINDOW_S).
    pub window_s: f64,
}

/// How one connection of the base link ended.
enum LinkEnd {
    /// The base sent its end, or the pipeline is done with the link.
    Finished,
    /// The connection was lost (closed, idle, I/O error, a peer over its bounds): re-dial.
    Lost(String),
    /// The configurations of base and UAV do not fit (on the first connection only): stop.
    Fatal(String),
}

/// Lines already received, so that a re-dial's backlog (the base's last 10.24 s) adds no duplicate:
/// every row before the last progress line, and the rows since it.
#[derive(Default)]
struct BaseSeen {
    progress: f64,
    since: Vec<(u16, u16, u64)>,
}

impl BaseSeen {
    /// Whether `b` is new (and notes it).
    fn fresh(&mut self, b: &BaseLine) -> bool {
        match *b {
            BaseLine::Pr { t_s, pci, sfn, .. } => {
                let key = (pci, sfn, t_s.to_bits());
                if t_s < self.progress || self.since.contains(&key) {
                    return false;
                }
                self.since.push(key);
                true
            }
            BaseLine::Progress { t_s } => {
                if t_s > self.progress {
                    self.progress = t_s;
                    self.since.retain(|k| f64::from_bits(k.2) >= t_s);
                }
                true
            }
            _ => true,
        }
    }
}

/// The state of the link across its connections.
struct Link<'a> {
    name: String,
    sub: &'a BaseSubscription,
    tx: Sender<NavMsg>,
    done: &'a AtomicBool,
    stats: &'a Stats,
    /// The newest UAV row time, f64 bits (the replay window's other reference).
    uav_newest: &'a AtomicU64,
    seen: BaseSeen,
    /// The newest epoch time accepted on the link, s.
    link_newest: f64,
    /// Lines accepted on any connection (0: the configuration is not yet confirmed).
    accepted: u64,
    logs: [RateLog; 5],
    /// The clock of `logs`.
    log_clock: Instant,
}

/// Kinds of rejected lines (index into `Link::logs`).
#[derive(Clone, Copy)]
enum Reject {
    Bad = 0,
    Auth = 1,
    Replay = 2,
    Stale = 3,
    Missing = 4,
}

/// The base-link subscriber thread. Base lines carry their times, so a dropped link is re-dialled
/// with backoff ([`BASE_REDIAL_FIRST`] doubling to [`BASE_REDIAL_MAX`]) until the pipeline ends; the
/// backlog the base sends a new subscriber fills the outage (duplicates skipped). A configuration
/// that cannot work (a key on one side only) sets `stop` and returns the error.
pub(super) fn base_thread(
    sub: &BaseSubscription,
    tx: Sender<NavMsg>,
    done: &AtomicBool,
    stop: &AtomicBool,
    stats: &Stats,
    uav_newest: &AtomicU64,
) -> Result<()> {
    let name = format!("tcp://{}", sub.hostport);
    if sub.key.is_none() {
        tracing::warn!(
            "base link {name}: unauthenticated: anyone who can reach it or sit on its path can \
             move the UAV's position (give both ends a key: base --key-file, stream --base-key-file)"
        );
    }
    let first = {
        use std::net::ToSocketAddrs;
        let resolved = sub.hostport.to_socket_addrs().map(|mut a| a.next());
        match resolved {
            Ok(Some(_)) => dial::dial(
                &sub.hostport,
                Retry {
                    initial_pause: Duration::ZERO,
                    first_pause: sub.policy.retry_every,
                    max_pause: sub.policy.retry_every,
                    give_up_after: Some(sub.policy.connect_within),
                },
                &|| done.load(Ordering::Relaxed),
                &mut |_, _, _| {},
            ),
            Ok(None) => Dialled::GaveUp(std::io::Error::other("no address")),
            Err(e) => Dialled::GaveUp(e),
        }
    };
    let mut stream = match first {
        Dialled::Connected(s, _) => s,
        Dialled::Stopped => return Ok(()),
        Dialled::GaveUp(e) => {
            let e = Error::io(&name, e);
            tracing::error!("base link {e}");
            let _ = tx.send(NavMsg::BaseGone);
            return Err(e);
        }
    };
    let mut link = Link {
        name: name.clone(),
        sub,
        tx,
        done,
        stats,
        uav_newest,
        seen: BaseSeen::default(),
        link_newest: f64::NEG_INFINITY,
        accepted: 0,
        logs: Default::default(),
        log_clock: Instant::now(),
    };
    loop {
        let why = match link.connection(stream) {
            LinkEnd::Finished => return Ok(()),
            LinkEnd::Fatal(why) => {
                let e = Error::Invalid(format!("base link {name}: {why}"));
                let _ = link.tx.send(NavMsg::BaseGone);
                stop.store(true, Ordering::Relaxed);
                return Err(e);
            }
            LinkEnd::Lost(why) => why,
        };
        tracing::warn!("base link {name}: {why}: re-dialling");
        let redial = dial::dial(
            &sub.hostport,
            Retry {
                initial_pause: BASE_REDIAL_FIRST,
                first_pause: BASE_REDIAL_FIRST,
                max_pause: BASE_REDIAL_MAX,
                give_up_after: None,
            },
            &|| done.load(Ordering::Relaxed),
            &mut |round, e, next| {
                tracing::warn!(
                    "base link {name}: re-dial attempt {round} failed ({e}); next in {:.1} s",
                    next.as_secs_f64()
                );
            },
        );
        stream = match redial {
            Dialled::Connected(s, round) => {
                Stats::add(&stats.base_redials, 1);
                tracing::warn!("base link {name}: re-connected (attempt {round})");
                s
            }
            Dialled::Stopped | Dialled::GaveUp(_) => return Ok(()),
        };
    }
}

impl Link<'_> {
    /// Counts `n` rejected (or missing) lines of `kind`; logs `what` at most once a second.
    fn reject(&mut self, kind: Reject, n: u64, what: &str) {
        let c = match kind {
            Reject::Bad => &self.stats.base_bad_lines,
            Reject::Auth => &self.stats.base_auth_failed,
            Reject::Replay => &self.stats.base_replayed,
            Reject::Stale => &self.stats.base_stale,
            Reject::Missing => &self.stats.base_missing,
        };
        Stats::add(c, n);
        if let Some(n) = self.logs[kind as usize].note(self.log_clock.elapsed().as_secs_f64()) {
            let more = if n > 1 {
                format!(" ({n} since the last such line)")
            } else {
                String::new()
            };
            tracing::warn!("base link {}: {what}{more}", self.name);
        }
    }

    /// Reads one connection until it ends.
    fn connection(&mut self, mut stream: TcpStream) -> LinkEnd {
        let _ = stream.set_read_timeout(Some(link_bounds::READ_TIMEOUT));
        let _ = stream.set_write_timeout(Some(link_bounds::READ_TIMEOUT));
        // A keyed base opens with `auth_required`, a plain one with its hello: the subscribe line
        // goes out only in answer to the first, so a plain base is recognised for what it is.
        let mut auth = self.sub.key.as_ref().map(|key| {
            let nonce = base_auth::new_nonce();
            Auth {
                key: key.clone(),
                guard: ReplayGuard::new(nonce, self.sub.window_s),
                nonce,
                subscribed: false,
            }
        });
        let mut c = Conn {
            first: self.accepted == 0,
            ok: 0,
            failed: 0,
        };
        let t0 = Instant::now();
        let mut reader = LineReader::new(link_bounds::MAX_LINE_BYTES);
        let mut budget = link_bounds::base_budget(t0);
        let mut spent = 0u64;
        let mut idle_since = t0;
        let mut said_keys_differ = false;
        loop {
            if self.done.load(Ordering::Relaxed) {
                return LinkEnd::Finished;
            }
            let next = match reader.next(&mut stream) {
                Ok(n) => n,
                Err(e) => return LinkEnd::Lost(e.to_string()),
            };
            let now = Instant::now();
            if !budget.spend(reader.bytes - spent, now) {
                Stats::add(&self.stats.base_floods, 1);
                return LinkEnd::Lost(format!(
                    "the base sent more than {:.1} MB/s (bounded input): a flood",
                    link_bounds::MAX_BYTES_PER_S * 1e-6
                ));
            }
            spent = reader.bytes;
            if !said_keys_differ
                && c.ok == 0
                && c.failed > 0
                && now.duration_since(t0) >= KEYS_DIFFER_AFTER
            {
                said_keys_differ = true;
                tracing::error!(
                    "base link {}: every line for {:.1} s failed authentication ({} \
                     lines, none accepted): the keys of base and UAV differ, or someone else answers",
                    self.name,
                    now.duration_since(t0).as_secs_f64(),
                    c.failed
                );
            }
            let text = match next {
                Next::Closed => return LinkEnd::Lost("closed by the base".into()),
                Next::Oversize(n) => {
                    Stats::add(&self.stats.base_oversize, 1);
                    return LinkEnd::Lost(format!(
                        "a line of more than {} bytes ({n} without a newline): cut",
                        link_bounds::MAX_LINE_BYTES
                    ));
                }
                Next::Pending => {
                    if idle_since.elapsed() >= self.sub.policy.idle {
                        return LinkEnd::Lost(format!(
                            "no {}line for {:.1} s: taken as gone",
                            if auth.is_some() { "authentic " } else { "" },
                            self.sub.policy.idle.as_secs_f64()
                        ));
                    }
                    continue;
                }
                Next::Line(t) => t,
            };
            let step = match &mut auth {
                None => self.plain_line(&text, &c),
                Some(a) => self.sealed_line(&text, a, &mut c, &mut stream),
            };
            let line = match step {
                Step::Line(l) => l,
                Step::Skip => continue,
                Step::End(end) => return end,
            };
            idle_since = now;
            self.accepted += 1;
            let end = line == BaseLine::End;
            if (self.seen.fresh(&line) && self.tx.send(NavMsg::Base(line)).is_err()) || end {
                return LinkEnd::Finished;
            }
        }
    }

    /// A line of an unauthenticated link: parsed, or skipped when bad; a keyed base ends the link
    /// (fatal on the first connection: the user must give the key).
    fn plain_line(&mut self, text: &str, c: &Conn) -> Step {
        match BaseLine::parse(text) {
            Ok(BaseLine::AuthRequired { .. }) => {
                let why = "the base authenticates its link (it was started with \
                           --key-file): give stream --base-key-file with the same key";
                Step::End(if c.first {
                    LinkEnd::Fatal(why.into())
                } else {
                    LinkEnd::Lost(why.into())
                })
            }
            Ok(b) => Step::Line(b),
            Err(e) => {
                self.reject(Reject::Bad, 1, &format!("skipped a bad line ({e})"));
                Step::Skip
            }
        }
    }

    /// A line of a keyed link: its MAC checked, then its connection, sequence and age; the base's
    /// `auth_required` answered with one subscribe line.
    fn sealed_line(
        &mut self,
        text: &str,
        a: &mut Auth,
        c: &mut Conn,
        stream: &mut TcpStream,
    ) -> Step {
        let sealed = match base_auth::open(&a.key, text) {
            Ok(s) => s,
            Err(Unsealed::Plain(BaseLine::AuthRequired { .. })) => {
                if !a.subscribed {
                    a.subscribed = true;
                    let line = format!("{}\n", base_auth::subscribe_line(&a.nonce));
                    if let Err(e) = stream.write_all(line.as_bytes()) {
                        return Step::End(LinkEnd::Lost(format!(
                            "sending the subscribe line: {e}"
                        )));
                    }
                }
                return Step::Skip;
            }
            Err(Unsealed::Plain(_)) if c.first && c.ok == 0 => {
                return Step::End(LinkEnd::Fatal(
                    "the base sends unauthenticated lines (an old base, or one started \
                     without --key-file) but --base-key-file is given"
                        .into(),
                ));
            }
            Err(Unsealed::Plain(_)) => {
                c.failed += 1;
                self.reject(Reject::Auth, 1, "refused an unauthenticated line");
                return Step::Skip;
            }
            Err(Unsealed::BadMac) => {
                c.failed += 1;
                self.reject(
                    Reject::Auth,
                    1,
                    "a line failed authentication (altered or forged, or the keys \
                     differ)",
                );
                return Step::Skip;
            }
            Err(Unsealed::Malformed(e)) => {
                self.reject(Reject::Bad, 1, &format!("skipped a bad line ({e})"));
                return Step::Skip;
            }
        };
        let uav = f64::from_bits(self.uav_newest.load(Ordering::Relaxed));
        let newest = self.link_newest.max(uav);
        match a.guard.check(&sealed, newest) {
            Ok(acc) if acc.missing > 0 => self.reject(
                Reject::Missing,
                acc.missing,
                &format!(
                    "{} lines missing before line {} (deleted on the path)",
                    acc.missing, sealed.seq
                ),
            ),
            Ok(_) => {}
            Err(Refused::OtherConnection) => {
                self.reject(
                    Reject::Replay,
                    1,
                    "refused an authentic line made for another connection (a \
                     replayed recording)",
                );
                return Step::Skip;
            }
            Err(Refused::Sequence { seq, last }) => {
                self.reject(
                    Reject::Replay,
                    1,
                    &format!("refused line {seq} after line {last} (repeated or reordered)"),
                );
                return Step::Skip;
            }
            Err(Refused::Stale { age_s }) => {
                // Only new data counts as stale: the backlog of a re-dial repeats what the link
                // already has.
                if self.seen.fresh(&sealed.msg) {
                    self.reject(
                        Reject::Stale,
                        1,
                        &format!(
                            "refused a line {age_s:.1} s older than the newest time \
                             known (window {:.1} s)",
                            self.sub.window_s
                        ),
                    );
                }
                return Step::Skip;
            }
        }
        if let Some(t) = sealed.t_s {
            self.link_newest = self.link_newest.max(t);
        }
        c.ok += 1;
        Step::Line(sealed.msg)
    }
}

/// What one line read from the base comes to.
enum Step {
    /// A line for the navigator.
    Line(BaseLine),
    /// Refused, or answered here: read on.
    Skip,
    /// The connection ends.
    End(LinkEnd),
}

/// One connection's counts: whether it is the link's first, and its authentic and failed lines.
struct Conn {
    first: bool,
    ok: u64,
    failed: u64,
}

/// A keyed link's state on one connection: the key, the replay guard of this connection's nonce,
/// and whether the subscribe line has gone out.
struct Auth {
    key: LinkKey,
    guard: ReplayGuard,
    nonce: [u8; base_auth::NONCE_BYTES],
    subscribed: bool,
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // Tests may unwrap (project rules).
mod tests {
    use super::*;
    use std::io::Read;
    use std::net::TcpListener;

    /// A keyed base that sends half a line and then nothing is cut after the idle time, re-dialled,
    /// and the second connection's lines arrive; the stall never blocks the thread's caller.
    #[test]
    fn half_a_line_then_silence_is_cut_after_the_idle_time_and_redialled() {
        let key = LinkKey::from_bytes(&[3; 32]).unwrap();
        let l = TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = l.local_addr().unwrap().to_string();
        let k = key.clone();
        let server = std::thread::spawn(move || {
            for conn in 0..2 {
                let (mut s, _) = l.accept().unwrap();
                s.write_all(b"{\"type\":\"auth_required\",\"version\":2}\n")
                    .unwrap();
                let mut buf = [0u8; 256];
                let n = s.read(&mut buf).unwrap();
                let nonce =
                    base_auth::parse_subscribe(&String::from_utf8_lossy(&buf[..n])).unwrap();
                let hello = r#"{"type":"hello","version":1,"position":[0,0,10],"clock_m":0}"#;
                let mut out = base_auth::seal(&k, &nonce, 0, None, hello) + "\n";
                if conn == 0 {
                    out += "{\"seq\":1,\"t_s\":null,\"no";
                } else {
                    out += &(base_auth::seal(&k, &nonce, 1, Some(1.0), r#"{"type":"end"}"#) + "\n");
                }
                s.write_all(out.as_bytes()).unwrap();
                let _ = s.read(&mut buf);
            }
        });
        let sub = BaseSubscription {
            hostport: addr,
            policy: TcpPolicy {
                idle: Duration::from_millis(400),
                ..TcpPolicy::default()
            },
            key: Some(key),
            window_s: base_auth::REPLAY_WINDOW_S,
        };
        let (tx, rx) = crossbeam_channel::bounded(64);
        let (done, stop, stats) = (
            AtomicBool::new(false),
            AtomicBool::new(false),
            Stats::default(),
        );
        let newest = AtomicU64::new(f64::NEG_INFINITY.to_bits());
        let t0 = Instant::now();
        base_thread(&sub, tx, &done, &stop, &stats, &newest).unwrap();
        let got: Vec<BaseLine> = rx
            .try_iter()
            .filter_map(|m| match m {
                NavMsg::Base(b) => Some(b),
                _ => None,
            })
            .collect();
        assert_eq!(got.last(), Some(&BaseLine::End), "{got:?}");
        assert_eq!(stats.base_redials.load(Ordering::Relaxed), 1);
        assert!(t0.elapsed() >= Duration::from_millis(400));
        assert!(!stop.load(Ordering::Relaxed));
        server.join().unwrap();
    }
}
