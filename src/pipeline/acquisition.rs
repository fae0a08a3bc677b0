//! The acquisition stage: collects the first `max_window_ms` of the stream (gaps zero-filled so that
//! indices stay on the stream's clock), searches it for cells, and hands the collected chunks on.
//!
//! "No output yet" is [`AcqOutput::Collecting`]; when a window holds no trackable cell the stage starts
//! collecting the next window (re-acquisition) and the samples in between go nowhere. At end of stream
//! [`AcquisitionStage::finish`] searches whatever was collected (a capture shorter than the window).

use super::Arrived;
use crate::{Error, Result};
use receiver::acquire::{acquire, AcquireConfig, CellReport};
use receiver::track::buffer::SampleWindow;
use receiver::track::TrackCell;
use std::sync::Arc;

/// Shortest stream worth searching, s: one PSS half-frame period (TS 36.211 6.11.1: every 5 ms).
const MIN_SEARCH_S: f64 = 0.005;

/// What the stage has after a chunk.
#[derive(Debug)]
pub enum AcqOutput {
    /// Still collecting the search window.
    Collecting,
    /// Cells found (with a MIB: trackable), frame starts on the stream's sample indices, and the
    /// chunks collected so far, to be tracked from the start.
    Cells {
        cells: Vec<TrackCell>,
        reports: Vec<CellReport>,
        collected: Vec<Arc<Arrived>>,
    },
    /// The window held no trackable cell; collecting the next one.
    NoCell { window_start: u64 },
}

/// The acquisition stage.
#[derive(Debug)]
pub struct AcquisitionStage {
    cfg: AcquireConfig,
    fs: f64,
    name: String,
    want: u64,
    collected: Vec<Arc<Arrived>>,
    win: SampleWindow,
}

impl AcquisitionStage {
    /// A stage for a stream at `fs` Hz named `name` (for log lines).
    pub fn new(cfg: &AcquireConfig, fs: f64, name: &str) -> Result<Self> {
        if !(cfg.max_window_ms.is_finite() && cfg.max_window_ms > 0.0) {
            return Err(Error::Invalid(format!(
                "acquisition window {} ms: must be > 0",
                cfg.max_window_ms
            )));
        }
        Ok(AcquisitionStage {
            cfg: cfg.clone(),
            fs,
            name: name.to_string(),
            want: (cfg.max_window_ms * 1e-3 * fs).ceil() as u64,
            collected: Vec::new(),
            win: SampleWindow::new(),
        })
    }

    /// Takes one chunk.
    pub fn process(&mut self, chunk: Arc<Arrived>) -> Result<AcqOutput> {
        // A gap longer than the window would make the window all zeros: start again after it.
        if let Some(last) = self.collected.last() {
            if chunk.chunk.first_sample > last.chunk.end_sample() + self.want {
                self.collected.clear();
                self.win = SampleWindow::new();
            }
        }
        self.win.push(&chunk.chunk);
        self.collected.push(chunk);
        if self.win.end() - self.win.start() < self.want {
            return Ok(AcqOutput::Collecting);
        }
        self.search()
    }

    /// End of stream: searches what was collected, if it is long enough to hold a cell.
    pub fn finish(&mut self) -> Result<AcqOutput> {
        let have = self.win.end() - self.win.start();
        if (have as f64) < MIN_SEARCH_S * self.fs {
            if have > 0 {
                tracing::warn!(
                    "{}: the stream ended after {have} samples, too short to search for cells",
                    self.name
                );
            }
            return Ok(AcqOutput::Collecting);
        }
        self.search()
    }

    fn search(&mut self) -> Result<AcqOutput> {
        let a = self.win.start();
        let b = (a + self.want).min(self.win.end());
        let x = self.win.slice(a, b).unwrap_or(&[]);
        let mut reports = acquire(x, self.fs, &self.cfg)
            .map_err(|e| Error::Invalid(format!("{}: acquisition: {e}", self.name)))?;
        for r in &mut reports {
            r.frame_start_sample += a as f64;
        }
        let mut cells = Vec::new();
        for r in &reports {
            match TrackCell::from_acquired(r) {
                Some(c) => cells.push(c),
                None => tracing::warn!(
                    "{}: PCI {} has no MIB (SFN unknown): no pseudoranges",
                    self.name,
                    r.pci
                ),
            }
        }
        let collected = std::mem::take(&mut self.collected);
        self.win = SampleWindow::new();
        if cells.is_empty() {
            return Ok(AcqOutput::NoCell { window_start: a });
        }
        Ok(AcqOutput::Cells {
            cells,
            reports,
            collected,
        })
    }
}
