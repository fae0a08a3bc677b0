//! Live statistics of a pipeline run: counters the stages bump (atomics, no locks on the sample path),
//! end-to-end latencies, and the once-a-second line on stderr.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;

/// Counters shared by the stages.
#[derive(Debug, Default)]
pub struct Stats {
    pub samples_in: AtomicU64,
    pub chunks_in: AtomicU64,
    /// Whole chunks dropped by a live source because the pipeline was behind, and their samples.
    pub dropped_chunks: AtomicU64,
    pub dropped_samples: AtomicU64,
    /// Samples the source itself reported missing (radio overflows).
    pub source_gap_samples: AtomicU64,
    pub non_finite: AtomicU64,
    pub cells: AtomicU64,
    pub cells_locked: AtomicU64,
    pub pseudoranges: AtomicU64,
    pub nav_epochs: AtomicU64,
    latencies_s: Mutex<Vec<f64>>,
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
    pub source_gap_samples: u64,
    pub non_finite: u64,
    pub cells: u64,
    pub cells_locked: u64,
    pub pseudoranges: u64,
    pub nav_epochs: u64,
    pub latency_p50_s: Option<f64>,
    pub latency_p99_s: Option<f64>,
    pub latency_max_s: Option<f64>,
}

impl Stats {
    pub fn add(c: &AtomicU64, n: u64) {
        c.fetch_add(n, Ordering::Relaxed);
    }

    /// Records one sample-in to position-out latency, s.
    pub fn latency(&self, s: f64) {
        if let Ok(mut v) = self.latencies_s.lock() {
            if v.len() >= LATENCIES_KEPT {
                v.remove(0);
            }
            v.push(s);
        }
    }

    pub fn snapshot(&self) -> StatsSnapshot {
        let g = |c: &AtomicU64| c.load(Ordering::Relaxed);
        let mut lat: Vec<f64> = self
            .latencies_s
            .lock()
            .map(|v| v.clone())
            .unwrap_or_default();
        lat.sort_by(f64::total_cmp);
        let pct = |p: f64| -> Option<f64> {
            if lat.is_empty() {
                return None;
            }
            let i = ((lat.len() - 1) as f64 * p).round() as usize;
            lat.get(i).copied()
        };
        StatsSnapshot {
            samples_in: g(&self.samples_in),
            chunks_in: g(&self.chunks_in),
            dropped_chunks: g(&self.dropped_chunks),
            dropped_samples: g(&self.dropped_samples),
            source_gap_samples: g(&self.source_gap_samples),
            non_finite: g(&self.non_finite),
            cells: g(&self.cells),
            cells_locked: g(&self.cells_locked),
            pseudoranges: g(&self.pseudoranges),
            nav_epochs: g(&self.nav_epochs),
            latency_p50_s: pct(0.5),
            latency_p99_s: pct(0.99),
            latency_max_s: lat.last().copied(),
        }
    }
}

impl StatsSnapshot {
    /// The live line: rates over `dt_s` since `prev`.
    pub fn line(&self, prev: &StatsSnapshot, dt_s: f64) -> String {
        let rate = (self.samples_in - prev.samples_in) as f64 / dt_s.max(1e-9);
        let ms = |v: Option<f64>| v.map_or("-".to_string(), |s| format!("{:.1}", s * 1e3));
        format!(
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
        )
    }
}
