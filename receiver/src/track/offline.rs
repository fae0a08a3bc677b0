//! Tracking every cell of a recorded capture: a search of its first 200 ms when no cells are given,
//! then the trackers served in time order, each epoch handed to a sink as it is made.

use super::buffer::SampleWindow;
use super::{CellTracker, Epoch, LockEvent, TrackCell, TrackConfig};
use crate::acquire::{acquire, AcquireConfig, CellReport};
use crate::iq::CaptureReader;
use crate::time::Timestamp;
use crate::Error;

/// Samples read per chunk from the capture: 64 Ki, a few ms at LTE rates, so the window of samples
/// kept for the trackers stays small.
const CHUNK_SAMPLES: usize = 1 << 16;

/// Tracks the cells `reports` (or, if None, those a search of the first 200 ms finds) through the
/// whole capture `reader` (named `name` in messages), handing each epoch to `sink` in time order;
/// sample 0 is at `start`, else at the capture's datetime. Returns the number of epochs. Loss of lock
/// and sample gaps are logged and tracked through, not errors; the first error of the sink ends it.
pub fn track_capture<E: From<Error>>(
    name: &str,
    reader: &mut CaptureReader,
    reports: Option<Vec<CellReport>>,
    start: Option<Timestamp>,
    sink: &mut dyn FnMut(&Epoch) -> Result<(), E>,
) -> Result<usize, E> {
    let cfg = TrackConfig::default();
    tracing::info!(?cfg, "track: effective configuration");
    let info = reader.info().clone();
    let reports = match reports {
        Some(r) => r,
        None => search_start(name, reader)?,
    };
    let t0 = start.or(info.datetime).unwrap_or_default();
    if start.is_none() && info.datetime.is_none() {
        tracing::warn!(
            "{name}: no capture datetime and no --start-time: times count from 1970-01-01T00:00:00Z (the UNIX epoch)"
        );
    }
    let mut trackers = Vec::new();
    for c in &reports {
        match TrackCell::from_acquired(c) {
            Some(tc) => trackers.push(
                CellTracker::new(&cfg, &tc, info.sample_rate, info.center_frequency, t0)
                    .map_err(|e| e.context(format!("{name}: PCI {}", c.pci)))?,
            ),
            None => tracing::warn!(
                "{name}: PCI {} has no MIB (SFN unknown): no pseudoranges",
                c.pci
            ),
        }
    }
    if trackers.is_empty() {
        tracing::warn!("{name}: no cell to track");
    }
    let mut win = SampleWindow::new();
    let mut rows = 0usize;
    let mut eof = false;
    loop {
        if let Some((epoch, event)) = serve_earliest(&mut trackers, &mut win) {
            log_event(event);
            if let Some(e) = epoch {
                sink(&e)?;
                rows += 1;
            }
            continue;
        }
        if eof || trackers.is_empty() {
            break;
        }
        match reader.next_chunk(CHUNK_SAMPLES)? {
            Some(ch) => {
                if let Some(g) = ch.gap_before {
                    tracing::warn!(
                        "{name}: {} samples missing before sample {}",
                        g.samples,
                        ch.first_sample
                    );
                }
                win.push(&ch);
            }
            None => eof = true,
        }
    }
    for t in &trackers {
        if !t.ever_locked() {
            tracing::warn!("{name}: PCI {} not found: never locked", t.pci());
        }
    }
    Ok(rows)
}

/// The cells a search of the capture's first `max_window_ms` finds; the reader is rewound after.
fn search_start(name: &str, reader: &mut CaptureReader) -> Result<Vec<CellReport>, Error> {
    let info = reader.info().clone();
    let acfg = AcquireConfig::default();
    let want = ((acfg.max_window_ms * 1e-3 * info.sample_rate) as u64).min(info.samples);
    let mut x = Vec::new();
    while (x.len() as u64) < want {
        let Some(ch) = reader.next_chunk(CHUNK_SAMPLES)? else {
            break;
        };
        x.extend_from_slice(&ch.samples);
    }
    reader.seek(0)?;
    acquire(&x, info.sample_rate, &acfg).map_err(|e| e.context(name))
}

/// Serves the tracker whose next frame starts earliest among those whose frame `win` holds, so epochs
/// come out in time order, then drops the samples no tracker needs any more. None when no tracker is
/// ready (more samples are needed, or there is no tracker).
pub fn serve_earliest(
    trackers: &mut [CellTracker],
    win: &mut SampleWindow,
) -> Option<(Option<Epoch>, Option<LockEvent>)> {
    let i = trackers
        .iter()
        .enumerate()
        .filter(|(_, t)| t.needs().1 <= win.end())
        .min_by_key(|(_, t)| t.needs().0)
        .map(|(i, _)| i)?;
    let t = &mut trackers[i];
    let a = t.needs().0.max(win.start());
    let out = match win.slice(a, win.end()) {
        Some(buf) => t.process_frame(buf, a),
        None => t.process_frame(&[], 0),
    };
    if let Some(lo) = trackers.iter().map(|t| t.needs().0).min() {
        win.discard_before(lo);
    }
    Some(out)
}

/// A lock event in the log: locked at info, loss of lock at warn.
fn log_event(event: Option<LockEvent>) {
    match event {
        Some(LockEvent::Locked {
            pci,
            frame_start_sample,
        }) => {
            tracing::info!(pci, frame_start_sample, "locked")
        }
        Some(LockEvent::Lost {
            pci,
            frame_start_sample,
        }) => {
            tracing::warn!(pci, frame_start_sample, "loss of lock")
        }
        None => {}
    }
}
