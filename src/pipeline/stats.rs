//! Live statistics of a pipeline run: counters the stages bump (atomics, no locks on the sample path),
//! end-to-end latencies, and the once-a-second line on stderr.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::Instant;

/// Counters shared by the stages.
#[derive(Debug, Default)]
pub struct Stats {
    pub samples_in: AtomicU64,
    pub chunks_in: AtomicU64,
    /// Whole chunks dropped by a live source because the pipeline was behind, and their samples.
    pub dropped_chunks: AtomicU64,
    pub dropped_samples: AtomicU64,
    /// Samples skipped on purpose by a live start (queued while the first window was searched).
    pub skipped_samples: AtomicU64,
    /// Samples the source itself reported missing (radio overflows).
    pub source_gap_samples: AtomicU64,
    pub non_finite: AtomicU64,
    pub cells: AtomicU64,
    pub cells_locked: AtomicU64,
    /// Lock events of all cells: locks gained (first locks and re-locks) and losses of lock.
    pub locks: AtomicU64,
    pub losses_of_lock: AtomicU64,
    pub pseudoranges: AtomicU64,
    /// Tracker events: SFN re-reads after a re-acquisition that corrected the frame count, and
    /// those that found no MIB (the count kept, unconfirmed).
    pub sfn_mismatches: AtomicU64,
    pub sfn_unconfirmed: AtomicU64,
    /// Times the base link was re-connected after it dropped.
    pub base_redials: AtomicU64,
    /// Base-link lines refused (base_subscriber): unparsable; failing authentication (forged,
    /// altered, wrong key, or plain on a keyed link); authentic but replayed (another connection's,
    /// repeated or out of order); older than the replay window; and lines missing from the
    /// sequence (deleted on the path). Connections cut for a line over the length limit, or for
    /// sending over the byte-rate limit.
    pub base_bad_lines: AtomicU64,
    pub base_auth_failed: AtomicU64,
    pub base_replayed: AtomicU64,
    pub base_stale: AtomicU64,
    pub base_missing: AtomicU64,
    pub base_oversize: AtomicU64,
    pub base_floods: AtomicU64,
    /// Live GNSS: MAVLink frames refused by signature checking (unsigned, bad signature, replayed,
    /// stale), bytes dropped over a sender's rate, and TCP/gpsd connections dialled again.
    pub gnss_refused: AtomicU64,
    pub gnss_over_rate_bytes: AtomicU64,
    pub gnss_redials: AtomicU64,
    pub nav_epochs: AtomicU64,
    /// Latencies, s, with the arrival of the samples they measure from.
    latencies_s: Mutex<Vec<(f64, Instant)>>,
    /// Trackers that have caught up once (their queue empty after a chunk), and when the last did.
    caught_up: AtomicU64,
    steady_from: Mutex<Option<Instant>>,
    started: Mutex<Option<Instant>>,
}

/// Latencies kept for the percentiles: the most recent this many (bounded memory; ~3 min at 100 Hz).
const LATENCIES_KEPT: usize = 20_000;

/// A snapshot for reports and benchmarks.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct StatsSnapshot {
    pub samples_in: u64,
    pub chunks_in: u64,
    pub dropped_chunks: u64,
    pub dropped_samples: u64,
    pub skipped_samples: u64,
    pub source_gap_samples: u64,
    pub non_finite: u64,
    pub cells: u64,
    pub cells_locked: u64,
    pub locks: u64,
    pub losses_of_lock: u64,
    pub pseudoranges: u64,
    pub sfn_mismatches: u64,
    pub sfn_unconfirmed: u64,
    pub base_redials: u64,
    pub base_bad_lines: u64,
    pub base_auth_failed: u64,
    pub base_replayed: u64,
    pub base_stale: u64,
    pub base_missing: u64,
    pub base_oversize: u64,
    pub base_floods: u64,
    pub gnss_refused: u64,
    pub gnss_over_rate_bytes: u64,
    pub gnss_redials: u64,
    pub nav_epochs: u64,
    pub latency_p50_s: Option<f64>,
    pub latency_p99_s: Option<f64>,
    pub latency_max_s: Option<f64>,
    /// The same over the steady state only: the epochs whose samples arrived after every tracker had
    /// caught up with the backlog queued while the first window was searched.
    pub steady_latency_p50_s: Option<f64>,
    pub steady_latency_p99_s: Option<f64>,
    pub steady_latency_max_s: Option<f64>,
    /// Start transient: from the first chunk's arrival to the moment every tracker had caught up, s.
    pub start_transient_s: Option<f64>,
}

impl Stats {
    pub fn add(c: &AtomicU64, n: u64) {
        c.fetch_add(n, Ordering::Relaxed);
    }

    /// Records one sample-in to position-out latency, s (measured now).
    pub fn latency(&self, s: f64) {
        let arrived = Instant::now()
            .checked_sub(std::time::Duration::from_secs_f64(s.max(0.0)))
            .unwrap_or_else(Instant::now);
        if let Ok(mut v) = self.latencies_s.lock() {
            if v.len() >= LATENCIES_KEPT {
                v.remove(0);
            }
            v.push((s, arrived));
        }
    }

    /// The first chunk arrived at `at` (the start of the transient).
    pub fn started(&self, at: Instant) {
        if let Ok(mut v) = self.started.lock() {
            v.get_or_insert(at);
        }
    }

    /// One tracker of `cells` caught up with its queue for the first time.
    pub fn caught_up(&self, cells: u64) {
        let n = self.caught_up.fetch_add(1, Ordering::Relaxed) + 1;
        if n == cells {
            if let Ok(mut v) = self.steady_from.lock() {
                v.get_or_insert_with(Instant::now);
            }
        }
    }

    pub fn snapshot(&self) -> StatsSnapshot {
        let g = |c: &AtomicU64| c.load(Ordering::Relaxed);
        let all: Vec<(f64, Instant)> = self
            .latencies_s
            .lock()
            .map(|v| v.clone())
            .unwrap_or_default();
        let steady_from = self.steady_from.lock().ok().and_then(|v| *v);
        let started = self.started.lock().ok().and_then(|v| *v);
        let mut lat: Vec<f64> = all.iter().map(|v| v.0).collect();
        let mut steady: Vec<f64> = all
            .iter()
            .filter(|v| steady_from.is_some_and(|s| v.1 >= s))
            .map(|v| v.0)
            .collect();
        lat.sort_by(f64::total_cmp);
        steady.sort_by(f64::total_cmp);
        let pct_of = |lat: &[f64], p: f64| -> Option<f64> {
            if lat.is_empty() {
                return None;
            }
            let i = ((lat.len() - 1) as f64 * p).round() as usize;
            lat.get(i).copied()
        };
        let pct = |p: f64| pct_of(&lat, p);
        StatsSnapshot {
            samples_in: g(&self.samples_in),
            chunks_in: g(&self.chunks_in),
            dropped_chunks: g(&self.dropped_chunks),
            dropped_samples: g(&self.dropped_samples),
            skipped_samples: g(&self.skipped_samples),
            source_gap_samples: g(&self.source_gap_samples),
            non_finite: g(&self.non_finite),
            cells: g(&self.cells),
            cells_locked: g(&self.cells_locked),
            locks: g(&self.locks),
            losses_of_lock: g(&self.losses_of_lock),
            pseudoranges: g(&self.pseudoranges),
            sfn_mismatches: g(&self.sfn_mismatches),
            sfn_unconfirmed: g(&self.sfn_unconfirmed),
            base_redials: g(&self.base_redials),
            base_bad_lines: g(&self.base_bad_lines),
            base_auth_failed: g(&self.base_auth_failed),
            base_replayed: g(&self.base_replayed),
            base_stale: g(&self.base_stale),
            base_missing: g(&self.base_missing),
            base_oversize: g(&self.base_oversize),
            base_floods: g(&self.base_floods),
            gnss_refused: g(&self.gnss_refused),
            gnss_over_rate_bytes: g(&self.gnss_over_rate_bytes),
            gnss_redials: g(&self.gnss_redials),
            nav_epochs: g(&self.nav_epochs),
            latency_p50_s: pct(0.5),
            latency_p99_s: pct(0.99),
            latency_max_s: lat.last().copied(),
            steady_latency_p50_s: pct_of(&steady, 0.5),
            steady_latency_p99_s: pct_of(&steady, 0.99),
            steady_latency_max_s: steady.last().copied(),
            start_transient_s: match (started, steady_from) {
                (Some(a), Some(b)) => Some(b.saturating_duration_since(a).as_secs_f64()),
                _ => None,
            },
        }
    }
}

impl StatsSnapshot {
    /// Base-link lines refused for security reasons (authentication, replay, staleness, length, rate).
    pub fn base_refused(&self) -> u64 {
        self.base_auth_failed
            + self.base_replayed
            + self.base_stale
            + self.base_oversize
            + self.base_floods
    }

    /// The live line: rates over `dt_s` since `prev`. What the links refused is appended only once
    /// something was (a run without attackers keeps the short line), as running totals.
    pub fn line(&self, prev: &StatsSnapshot, dt_s: f64) -> String {
        let rate = (self.samples_in - prev.samples_in) as f64 / dt_s.max(1e-9);
        let ms = |v: Option<f64>| v.map_or("-".to_string(), |s| format!("{:.1}", s * 1e3));
        let mut line = format!(
            "stats: in {:.2} Msamples ({:.2} Msps), dropped {} samples ({} chunks), cells locked {}/{}, \
             pseudoranges {}, epochs {}, latency p50 {} ms p99 {} ms",
            self.samples_in as f64 * 1e-6,
            rate * 1e-6,
            self.dropped_samples,
            self.dropped_chunks,
            self.cells_locked,
            self.cells,
            self.pseudoranges,
            self.nav_epochs,
            ms(self.latency_p50_s),
            ms(self.latency_p99_s),
        );
        if self.base_refused() > 0 {
            line += &format!(
                ", base refused {} (auth {}, replayed {}, stale {}, oversize {}, floods {})",
                self.base_refused(),
                self.base_auth_failed,
                self.base_replayed,
                self.base_stale,
                self.base_oversize,
                self.base_floods
            );
        }
        if self.gnss_refused > 0 || self.gnss_over_rate_bytes > 0 {
            line += &format!(
                ", gnss refused {} frames, {} B over rate",
                self.gnss_refused, self.gnss_over_rate_bytes
            );
        }
        if self.gnss_redials > 0 {
            line += &format!(", gnss re-dials {}", self.gnss_redials);
        }
        line
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // Tests may unwrap (project rules).
mod tests {
    use super::*;

    #[test]
    fn the_live_line_names_what_the_links_refused_once_they_refused_something() {
        let quiet = StatsSnapshot::default();
        let q = quiet.line(&quiet, 1.0);
        assert!(!q.contains("refused") && !q.contains("re-dials"), "{q}");
        let hit = StatsSnapshot {
            base_auth_failed: 3,
            base_replayed: 2,
            gnss_refused: 7,
            gnss_redials: 1,
            ..StatsSnapshot::default()
        };
        let l = hit.line(&quiet, 1.0);
        assert!(
            l.contains("base refused 5 (auth 3, replayed 2, stale 0, oversize 0, floods 0)"),
            "{l}"
        );
        assert!(l.contains("gnss refused 7 frames, 0 B over rate"), "{l}");
        assert!(l.contains("gnss re-dials 1"), "{l}");
    }
}
