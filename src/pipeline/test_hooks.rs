//! Test-only fault injection for the reliability tests that run the real binary:
//! environment variables read once, at the first pipeline run of the process. Unset, nothing changes.
//!
//! * `CELLNAV_TEST_SINK_STALL_MS=N`: the sink sleeps N ms before its first result (a stalled sink).
//! * `CELLNAV_TEST_STALL_STAGE=tracking:N:MS`: the first cell's tracker sleeps MS ms before its
//!   chunk N + 1 (a stalled stage).
//! * `CELLNAV_TEST_PANIC_STAGE=tracking:N`: the first cell's tracker panics on its chunk N + 1.
//!
//! Not for operational use: they exist so that `tests/it/reliability_stall.rs` can stall and crash a
//! stage of a `cellnav stream` process and check what the process does about it.

use super::sink::Sink;
use crate::Result;
use navigator::navigate::NavEpoch;
use receiver::track::{Epoch, LockEvent, TrackEvent};
use std::sync::OnceLock;
use std::time::Duration;

/// The hooks in force.
#[derive(Debug, Default, Clone, Copy)]
pub struct Hooks {
    pub sink_stall: Option<Duration>,
    /// Chunks the first tracker takes before it stalls, and for how long.
    pub stall_tracking: Option<(u64, Duration)>,
    /// Chunks the first tracker takes before it panics.
    pub panic_tracking_after: Option<u64>,
}

/// The hooks, from the environment at the first call.
pub fn get() -> Hooks {
    static HOOKS: OnceLock<Hooks> = OnceLock::new();
    *HOOKS.get_or_init(|| {
        let var = |k: &str| std::env::var(k).ok().filter(|v| !v.is_empty());
        let mut h = Hooks::default();
        if let Some(v) = var("CELLNAV_TEST_SINK_STALL_MS") {
            match v.parse::<u64>() {
                Ok(ms) => h.sink_stall = Some(Duration::from_millis(ms)),
                Err(_) => tracing::warn!("CELLNAV_TEST_SINK_STALL_MS={v:?}: not a number: ignored"),
            }
        }
        if let Some(v) = var("CELLNAV_TEST_STALL_STAGE") {
            let parsed = v.strip_prefix("tracking:").and_then(|r| {
                let (n, ms) = r.split_once(':')?;
                Some((n.parse().ok()?, Duration::from_millis(ms.parse().ok()?)))
            });
            match parsed {
                Some(p) => h.stall_tracking = Some(p),
                None => tracing::warn!(
                    "CELLNAV_TEST_STALL_STAGE={v:?}: expected tracking:CHUNKS:MS: ignored"
                ),
            }
        }
        if let Some(v) = var("CELLNAV_TEST_PANIC_STAGE") {
            match v.strip_prefix("tracking:").map(str::parse::<u64>) {
                Some(Ok(n)) => h.panic_tracking_after = Some(n),
                _ => tracing::warn!(
                    "CELLNAV_TEST_PANIC_STAGE={v:?}: expected tracking:CHUNKS: ignored"
                ),
            }
        }
        if h.sink_stall.is_some() || h.stall_tracking.is_some() || h.panic_tracking_after.is_some()
        {
            tracing::warn!("test hooks in force: {h:?}");
        }
        h
    })
}

/// Called by the first cell's tracker before each chunk, with the chunks it has taken.
pub fn tracking_chunk(cell: usize, taken: u64) {
    if cell != 0 {
        return;
    }
    let h = get();
    if let Some((n, d)) = h.stall_tracking {
        if n == taken {
            tracing::warn!("test hook: the tracker stalls for {:.1} s", d.as_secs_f64());
            std::thread::sleep(d);
        }
    }
    if h.panic_tracking_after == Some(taken) {
        panic!("CELLNAV_TEST_PANIC_STAGE: the tracker panics after {taken} chunks (test hook)");
    }
}

/// The sink, stalled once before its first result if the hook says so.
pub fn wrap_sink(sink: Box<dyn Sink>) -> Box<dyn Sink> {
    match get().sink_stall {
        Some(d) => Box::new(Stalled {
            inner: sink,
            stall: Some(d),
        }),
        None => sink,
    }
}

struct Stalled {
    inner: Box<dyn Sink>,
    stall: Option<Duration>,
}

impl Stalled {
    fn maybe_stall(&mut self) {
        if let Some(d) = self.stall.take() {
            tracing::warn!("test hook: the sink stalls for {:.1} s", d.as_secs_f64());
            std::thread::sleep(d);
        }
    }
}

impl Sink for Stalled {
    fn pseudorange(&mut self, e: &Epoch) -> Result<()> {
        self.maybe_stall();
        self.inner.pseudorange(e)
    }
    fn nav(&mut self, e: &NavEpoch) -> Result<()> {
        self.maybe_stall();
        self.inner.nav(e)
    }
    fn lock_event(&mut self, ev: &LockEvent) -> Result<()> {
        self.inner.lock_event(ev)
    }
    fn track_event(&mut self, ev: &TrackEvent) -> Result<()> {
        self.inner.track_event(ev)
    }
    fn progress(&mut self, t_s: f64) -> Result<()> {
        self.inner.progress(t_s)
    }
    fn finish(&mut self) -> Result<()> {
        self.inner.finish()
    }
}
