//! The tracking stage of one cell: the cell's tracker fed frame by frame, exactly as `cellnav track`
//! does, from the stream segments every cell shares (no copy per cell), plus the handling of gaps.
//!
//! A gap in a live stream up to [`GAP_FILL_MAX_FRAMES`] is zero-filled in the shared segment (the frames
//! it touches are tracked on the zeros, indices stay on the stream's clock); after a longer one the
//! samples start a new segment, and every frame that is not whole in one segment (it touches or lies in
//! the gap) is coasted through without a measurement, counting towards loss of lock. "No output yet" is an empty [`TrackOutput::epochs`];
//! the watermark says how far the cell is.

use crate::Result;
use receiver::time::Timestamp;
use receiver::track::buffer::SharedSegment;
use receiver::track::{CellTracker, Epoch, LockEvent, TrackCell, TrackConfig, TrackEvent};

/// Frames of samples a tracker reads at most for one frame, with margin: the frame itself, or a PSS
/// search span (a frame plus a symbol, `CellTracker::needs`), plus the timing window. The shared
/// segments repeat this much of the previous one.
pub const MAX_READ_FRAMES: u64 = 2;

/// Gaps up to this many 10 ms frames are zero-filled; longer ones start a new segment (2 frames: a
/// tagged 1920-sample drop at 7.68 Msps then moves no pseudorange by more than 0.0024 samples,
/// tests/it/reliability_drops.rs, where coasting cost each cell the frame; the zeros take no more memory
/// than the samples they stand for).
pub const GAP_FILL_MAX_FRAMES: u64 = 2;

/// One cell's output for one chunk.
#[derive(Debug, Default)]
pub struct TrackOutput {
    pub epochs: Vec<Epoch>,
    pub events: Vec<LockEvent>,
    /// Tracker events besides lock changes (SFN re-reads after a re-acquisition).
    pub track_events: Vec<TrackEvent>,
}

/// The tracking stage of one cell.
#[derive(Debug)]
pub struct TrackingStage {
    tracker: CellTracker,
    fs: f64,
    t0: Timestamp,
    locked: bool,
}

impl TrackingStage {
    /// A stage for `cell` of a stream at `fs` Hz (centre `fc`) whose sample 0 is at `t0`.
    pub fn new(
        cfg: &TrackConfig,
        cell: &TrackCell,
        fs: f64,
        fc: Option<f64>,
        t0: Timestamp,
    ) -> Result<Self> {
        Ok(TrackingStage {
            tracker: CellTracker::new(cfg, cell, fs, fc, t0)?,
            fs,
            t0,
            locked: false,
        })
    }

    pub fn pci(&self) -> u16 {
        self.tracker.pci()
    }

    /// Whether the cell is locked now.
    pub fn locked(&self) -> bool {
        self.locked
    }

    /// Whether the cell was ever locked.
    pub fn ever_locked(&self) -> bool {
        self.tracker.ever_locked()
    }

    /// UNIX time before which this cell will emit no more epochs: the start of the samples its next
    /// frame needs (an epoch's time lies inside them).
    pub fn watermark_s(&self) -> f64 {
        self.t0.at_sample(self.tracker.needs().0, self.fs).as_f64()
    }

    /// Tracks every frame that the stream up to sample `end`, held in `seg`, completes. Frames that
    /// began before `seg` (only after a gap: a segment repeats what a frame needs of the previous
    /// one) are coasted through.
    pub fn process(&mut self, seg: &SharedSegment, end: u64) -> TrackOutput {
        let mut out = TrackOutput::default();
        while self.tracker.needs().1 <= end {
            let from = self.tracker.needs().0.max(seg.start());
            let (epoch, ev) = match seg.slice(from, end) {
                Some(buf) => self.tracker.process_frame(buf, from),
                None => self.tracker.process_frame(&[], 0),
            };
            if let Some(e) = ev {
                self.locked = matches!(e, LockEvent::Locked { .. });
                out.events.push(e);
            }
            if let Some(e) = epoch {
                out.epochs.push(e);
            }
        }
        out.track_events = self.tracker.take_events();
        out
    }
}
