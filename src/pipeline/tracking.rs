//! The tracking stage of one cell: a sliding sample window feeding the cell's tracker frame by frame,
//! exactly as `cellnav track` does, plus the handling of gaps in a live stream.
//!
//! A gap up to [`GAP_FILL_MAX_FRAMES`] frames is zero-filled (indices stay on the stream's clock; the
//! frames it touches give no measurement and count towards loss of lock). A longer gap is skipped: the
//! tracker coasts through its frames without samples (bounded memory) and the window restarts after
//! it. "No output yet" is an empty [`TrackOutput::epochs`]; the watermark says how far the cell is.

use crate::Result;
use receiver::iq::SampleChunk;
use receiver::time::Timestamp;
use receiver::track::buffer::SampleWindow;
use receiver::track::{CellTracker, Epoch, LockEvent, TrackCell, TrackConfig};

/// Gaps up to this many 10 ms frames are zero-filled; longer ones are skipped (2 frames: the
/// zero-filled memory stays under that of the frames the tracker holds anyway).
pub const GAP_FILL_MAX_FRAMES: u64 = 2;

/// One cell's output for one chunk.
#[derive(Debug, Default)]
pub struct TrackOutput {
    pub epochs: Vec<Epoch>,
    pub events: Vec<LockEvent>,
}

/// The tracking stage of one cell.
#[derive(Debug)]
pub struct TrackingStage {
    tracker: CellTracker,
    win: SampleWindow,
    fs: f64,
    t0: Timestamp,
    max_fill: u64,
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
            win: SampleWindow::new(),
            fs,
            t0,
            max_fill: (GAP_FILL_MAX_FRAMES as f64 * 0.01 * fs).ceil() as u64,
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

    /// Takes one chunk and tracks every frame it completes.
    pub fn process(&mut self, chunk: &SampleChunk) -> TrackOutput {
        let mut out = TrackOutput::default();
        let end = self.win.end();
        if self.win.end() > 0 && chunk.first_sample > end + self.max_fill {
            // Coast through the frames that lie wholly inside the gap, then restart the window.
            while self.tracker.needs().1 <= chunk.first_sample {
                let (_, ev) = self.tracker.process_frame(&[], 0);
                self.note(ev, &mut out);
            }
            self.win = SampleWindow::new();
        }
        self.win.push(chunk);
        while self.tracker.needs().1 <= self.win.end() {
            let (a, _) = self.tracker.needs();
            let from = a.max(self.win.start());
            let (epoch, ev) = match self.win.slice(from, self.win.end()) {
                Some(buf) => self.tracker.process_frame(buf, from),
                None => self.tracker.process_frame(&[], 0),
            };
            self.note(ev, &mut out);
            if let Some(e) = epoch {
                out.epochs.push(e);
            }
            self.win.discard_before(self.tracker.needs().0);
        }
        out
    }

    fn note(&mut self, ev: Option<LockEvent>, out: &mut TrackOutput) {
        if let Some(e) = ev {
            self.locked = matches!(e, LockEvent::Locked { .. });
            out.events.push(e);
        }
    }
}
