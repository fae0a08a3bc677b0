//! The staged-thread pipeline: source -> acquisition -> tracking (one thread per cell) -> differencing
//! and EKF -> sinks, each stage on its own thread, joined by bounded crossbeam channels.
//!
//! The stages themselves are plain structs in the sibling modules (no threads there); this module only
//! wires them. Flow control: a file source blocks when the first queue is full (backpressure); a live
//! source never blocks: it drops the whole chunk, counts it, and the next chunk it sends carries the
//! gap (`gap_before`); tracking coasts through the frames the gap touches. Every queue holds at most
//! `buffer_s` of samples, counted in samples whatever the chunk sizes, so memory is bounded. After
//! acquisition the stream is written once into segments that every cell's tracker reads (no copy
//! per cell). The end of the source (or Ctrl-C via `stop`, or a stage that failed
//! or panicked) closes the channels in order, and every stage flushes what it holds downstream before
//! it exits. See docs/pipeline.md.

pub mod acquisition;
pub mod base_auth;
pub mod base_link;
pub mod base_subscriber;
pub mod dial;
pub mod gnss_in;
pub mod gnss_tcp;
pub mod link_bounds;
pub mod mavlink_out;
pub mod navigation;
pub mod sink;
pub mod stats;
// Fault injection for the reliability tests: compiled into debug and test builds only, so a release
// binary reads no `CELLNAV_TEST_*` variable (docs/decisions.md, "Test hooks").
#[cfg(debug_assertions)]
pub mod test_hooks;
#[cfg(not(debug_assertions))]
mod test_hooks {
    use super::sink::Sink;

    /// Release builds: no hooks, the sink as given.
    #[inline(always)]
    pub fn wrap_sink(sink: Box<dyn Sink>) -> Box<dyn Sink> {
        sink
    }

    /// Release builds: no hooks.
    #[inline(always)]
    pub fn tracking_chunk(_cell: usize, _taken: u64) {}
}
pub mod tracking;

use crate::{Error, Result};
use acquisition::{AcqOutput, AcquisitionStage};
use base_link::BaseLine;
pub use base_subscriber::{BaseSubscription, BASE_REDIAL_FIRST, BASE_REDIAL_MAX};
use crossbeam_channel::{bounded, Receiver, RecvTimeoutError, Sender, TrySendError};
use navigation::NavStage;
use navigator::ekf::GnssFix;
use navigator::navigate::{Counters, NavEpoch, Rejection};
use navigator::online::OnlineNavigator;
use navigator::track::TrackRow;
use receiver::acquire::{AcquireConfig, CellReport};
use receiver::iq::{Gap, SampleChunk};
use receiver::source::{Next, SampleSource, StreamEnd};
use receiver::time::Timestamp;
use receiver::track::buffer::{SharedSegment, SharedWindow};
use receiver::track::{Epoch, LockEvent, TrackConfig, TrackEvent};
use sink::Sink;
use stats::{Stats, StatsSnapshot};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread;
use std::time::{Duration, Instant};
use tracking::TrackingStage;

/// Default chunk length, s of samples: 4 ms keeps the chunking's share of the latency small (target
/// p99 <= 50 ms, docs/pipeline.md) at a few hundred channel messages per second.
pub const CHUNK_S: f64 = 0.004;
/// Smallest chunk, samples (per-message overhead at low rates).
pub const MIN_CHUNK_SAMPLES: usize = 4096;
/// Default queue length between stages, s of samples: long enough to hold the samples that arrive
/// while a 200 ms window is searched (acquisition takes ~0.3-1 s on this 2-core machine).
pub const BUFFER_S: f64 = 2.0;
/// Wall-clock time the navigation stage waits, after the UAV stream ended, for a base link to catch
/// up with the last UAV rows, s.
pub const BASE_CATCH_UP_S: f64 = 5.0;
/// Default sink queue, messages: about a second of rows and epochs of 4 cells at 100 Hz.
pub const SINK_QUEUE: usize = 1024;
/// Poll period of threads that must notice a stop while waiting, ms.
const POLL_MS: u64 = 200;
/// Smallest chunk the source queue is sized for when the source drops, samples: a live source hands
/// over what each read returns, and TCP reads of a real-time stream are a few thousand samples (8192
/// from the benchmark's server), far under the 4 ms chunk. The queue counts its samples against
/// `buffer_s` (the limit that matters); this only bounds its messages. Sizing it by the nominal chunk
/// made the 2 s queue hold 130-180 ms at 23.04-30.72 Msps: the samples that arrived while the first
/// window was searched were dropped.
pub const QUEUE_MIN_CHUNK_SAMPLES: usize = 1024;
/// Length of a segment of the shared stream the trackers read, 10 ms frames: the segments after
/// the first repeat [`tracking::MAX_READ_FRAMES`] of the one before, 2/10 of a copy more; a longer
/// one holds more memory while its slowest reader is in it.
pub const SEGMENT_FRAMES: u64 = 10;
/// One LTE frame, s (TS 36.211 4.1).
const FRAME_S: f64 = 0.01;
/// SFNs count frames modulo 1024 (TS 36.211 6.6: 10 bits, 6 in the MIB and 4 from the PBCH timing).
const SFN_PERIOD: u64 = 1024;
/// A tracker has caught up with the backlog queued while the first window was searched when it
/// tracks a chunk within this of its arrival, s: one frame (backlog chunks are hundreds of ms old,
/// steady-state ones about 1 ms). An empty queue alone said so too early: the backlog can still sit
/// in the source queue while the fan-out is starved of CPU.
pub const CAUGHT_UP_AGE_S: f64 = FRAME_S;

/// What a cell's tracker is handed per chunk: where the stream is now (in the shared segment), and
/// the chunk's gap flag and arrival time.
#[derive(Debug, Clone)]
struct Feed {
    seg: Arc<SharedSegment>,
    /// The stream up to this sample is in `seg`.
    end: u64,
    first_sample: u64,
    gap_before: Option<Gap>,
    at: Instant,
}

/// A chunk and when it arrived from the source (for the latency figures).
#[derive(Debug)]
pub struct Arrived {
    pub chunk: SampleChunk,
    pub at: Instant,
}

/// Pipeline settings.
#[derive(Debug, Clone)]
pub struct Config {
    pub acquire: AcquireConfig,
    pub track: TrackConfig,
    /// Samples per chunk (0: CHUNK_S of samples, at least MIN_CHUNK_SAMPLES).
    pub chunk_samples: usize,
    /// Queue length between stages, s of samples.
    pub buffer_s: f64,
    /// Drop whole chunks when behind (live sources) instead of holding the source back.
    pub drop_when_behind: bool,
    /// Time of sample 0; None: from the source (the capture's datetime, or the first chunk's time).
    pub start_time: Option<Timestamp>,
    /// Period of the live statistics line on stderr (None: no line).
    pub stats_every: Option<Duration>,
    /// Results queued for the sink, messages (rows, epochs): a sink stalled longer than this holds
    /// the stages back, and then a live source drops.
    pub sink_queue: usize,
    /// Live start: once the cells are found, track from the newest samples, skipping those queued
    /// while the window was searched (counted in `skipped_samples`, not dropped: nothing was lost
    /// by falling behind), with each cell's timing moved on by whole frames. The rows of the first
    /// ~0.5 s are not produced, and there is no start transient of late rows. Off by default: the
    /// output then equals offline `navigate` on the same capture.
    pub live_start: bool,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            acquire: AcquireConfig::default(),
            track: TrackConfig::default(),
            chunk_samples: 0,
            buffer_s: BUFFER_S,
            drop_when_behind: false,
            start_time: None,
            stats_every: Some(Duration::from_secs(1)),
            sink_queue: SINK_QUEUE,
            live_start: false,
        }
    }
}

/// Where the base's pseudoranges come from.
#[derive(Debug, Clone)]
pub enum BaseInput {
    /// Rows known up front (a base pseudorange file, or a base capture tracked first).
    Rows(Vec<TrackRow>),
    /// A `cellnav base` link. Its hello sets the base position and clock.
    Tcp(BaseSubscription),
}

/// The navigation part of a run.
#[derive(Debug)]
pub struct NavSetup {
    pub navigator: OnlineNavigator,
    pub gnss: Vec<GnssFix>,
    pub base: BaseInput,
}

/// What a run did.
#[derive(Debug, Clone, Default)]
pub struct RunReport {
    pub stats: StatsSnapshot,
    /// How the source ended (None: stopped, or failed).
    pub end: Option<StreamEnd>,
    /// Stopped by `stop` (Ctrl-C).
    pub interrupted: bool,
    pub cells: Vec<CellReport>,
    pub counters: Option<Counters>,
    pub rejections: Vec<Rejection>,
    pub wall_s: f64,
    /// A live GNSS source's figures (None: fixes from a file).
    pub gnss_live: Option<GnssLiveReport>,
}

/// What a live GNSS source did: its parser's counts, and the fixes' fate and latency.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct GnssLiveReport {
    pub input: gnss_in::GnssInCounts,
    pub watch: navigation::GnssWatchReport,
}

enum NavMsg {
    Cells(usize),
    Epochs {
        cell: usize,
        epochs: Vec<Epoch>,
        events: Vec<LockEvent>,
        track_events: Vec<TrackEvent>,
        at: Instant,
        watermark_s: f64,
    },
    CellDone(usize),
    /// The acquisition thread and every tracker have ended (sent on every exit path).
    UavEnd,
    Base(BaseLine),
    BaseGone,
    Gnss(gnss_in::LiveFix),
}

enum SinkMsg {
    Pr(Epoch),
    Lock(LockEvent),
    Track(TrackEvent),
    Nav(Box<NavEpoch>),
    Progress(f64),
    Gnss { t_s: f64, satellites: Option<u8> },
}

fn panicked(stage: &str) -> Error {
    Error::Invalid(format!("pipeline: the {stage} stage panicked"))
}

/// Runs the pipeline from `source` to `sink` until the source ends or `stop` is set. Outputs are
/// flushed in every case; the error of the first failed stage is returned after all have stopped.
pub fn run(
    source: Box<dyn SampleSource>,
    cfg: &Config,
    nav: Option<NavSetup>,
    sink: Box<dyn Sink>,
    stop: Arc<AtomicBool>,
) -> Result<RunReport> {
    run_with(source, cfg, nav, None, sink, stop)
}

/// [`run`] with the GNSS fixes coming live from `live_gnss` (the fixes of `nav` are then ignored).
/// The source is opened here, before any thread starts: a port that cannot be opened is an error.
pub fn run_with(
    source: Box<dyn SampleSource>,
    cfg: &Config,
    nav: Option<NavSetup>,
    live_gnss: Option<gnss_in::GnssConfig>,
    sink: Box<dyn Sink>,
    stop: Arc<AtomicBool>,
) -> Result<RunReport> {
    let gnss_io = match &live_gnss {
        Some(c) => Some((
            gnss_in::Transport::open(&c.spec)?,
            gnss_in::GnssReader::new(c)?,
        )),
        None => None,
    };
    let live = gnss_io.is_some();
    let sink = test_hooks::wrap_sink(sink);
    let info = source.info().clone();
    let fs = info.sample_rate;
    if !(fs.is_finite() && fs > 0.0) {
        return Err(Error::Invalid(format!("{}: sample rate {fs}", info.name)));
    }
    let Sizing {
        chunk,
        cap,
        budget,
        src_cap,
    } = Sizing::new(cfg, fs);
    let queued = AtomicU64::new(0);
    let queued_ref = &queued;
    let stats = Arc::new(Stats::default());
    let done = Arc::new(AtomicBool::new(false));
    let t_start = Instant::now();
    let (src_tx, src_rx) = bounded::<Arc<Arrived>>(src_cap);
    let (nav_tx, nav_rx) = bounded::<NavMsg>(cap.max(64));
    let (sink_tx, sink_rx) = bounded::<SinkMsg>(cfg.sink_queue.max(1));
    let (gnss, base_input, navigator) = match nav {
        Some(n) => (n.gnss, Some(n.base), Some(n.navigator)),
        None => (Vec::new(), None, None),
    };
    let cells_found: Mutex<Vec<CellReport>> = Mutex::new(Vec::new());
    // The newest UAV row time (f64 bits): the base link's replay window measures age against it.
    let uav_newest = AtomicU64::new(f64::NEG_INFINITY.to_bits());
    // Every thread is scoped: they share these by reference.
    let (st, dn, sp, newest, cells) = (&*stats, &*done, &*stop, &uav_newest, &cells_found);

    let results = thread::scope(|s| {
        let q = SourceQueue {
            drop_when_behind: cfg.drop_when_behind,
            queued: queued_ref,
            budget,
        };
        let h_src = s.spawn(move || source_thread(source, chunk, src_tx, q, st, sp));
        // Acquisition and the per-cell trackers; the navigation hears the UAV side end either way.
        let acq_tx = nav_tx.clone();
        let h_acq = s.spawn(move || {
            let end_tx = acq_tx.clone();
            let src = Queue {
                rx: src_rx,
                queued: queued_ref,
            };
            let r = acquisition_thread(s, cfg, &info, src, acq_tx, cap, st, cells);
            let _ = end_tx.send(NavMsg::UavEnd);
            r
        });
        let (base_rows, h_base) = match base_input {
            Some(BaseInput::Rows(r)) => (r, None),
            Some(BaseInput::Tcp(sub)) => {
                let tx = nav_tx.clone();
                let h = s.spawn(move || base_subscriber::base_thread(&sub, tx, dn, sp, st, newest));
                (Vec::new(), Some(h))
            }
            None => (Vec::new(), None),
        };
        let file_base = h_base.is_none();
        let h_gnss = gnss_io.map(|(transport, reader)| {
            let tx = nav_tx.clone();
            s.spawn(move || gnss_thread(transport, reader, tx, dn, sp, st))
        });
        drop(nav_tx);
        let h_nav = s.spawn(move || {
            let links = NavLinks {
                rx: nav_rx,
                sink: &sink_tx,
                stats: st,
                uav_newest: newest,
            };
            navigation_stage((navigator, &gnss, live), base_rows, file_base, links)
        });
        let h_sink = s.spawn(move || sink_thread(sink, sink_rx, st));
        if let Some(every) = cfg.stats_every {
            s.spawn(move || print_stats(st, dn, every));
        }
        let src = h_src.join().map_err(|_| panicked("source"));
        let acq = h_acq.join().map_err(|_| panicked("acquisition"));
        let nav = h_nav.join().map_err(|_| panicked("navigation"));
        done.store(true, Ordering::Relaxed);
        let base = h_base.map(|h| h.join().map_err(|_| panicked("base link")));
        let gnss = h_gnss.map(|h| h.join().map_err(|_| panicked("GNSS input")));
        let sink = h_sink.join().map_err(|_| panicked("sink"));
        StageResults {
            src,
            acq,
            nav,
            base,
            gnss,
            sink,
        }
    });
    let (mut report, first_err) = results.into_report();
    report.stats = stats.snapshot();
    report.cells = cells_found.into_inner().unwrap_or_default();
    report.wall_s = t_start.elapsed().as_secs_f64();
    match first_err {
        Some(e) => Err(e),
        None => Ok(report),
    }
}

/// Chunk and queue sizes: samples per chunk, messages per stage queue, the most samples a dropping
/// source may queue, and the source queue's length in messages.
struct Sizing {
    chunk: usize,
    cap: usize,
    budget: u64,
    src_cap: usize,
}

impl Sizing {
    fn new(cfg: &Config, fs: f64) -> Sizing {
        let chunk = if cfg.chunk_samples > 0 {
            cfg.chunk_samples
        } else {
            ((CHUNK_S * fs) as usize).max(MIN_CHUNK_SAMPLES)
        };
        let cap = ((cfg.buffer_s * fs / chunk as f64).ceil() as usize).max(2);
        let budget = ((cfg.buffer_s * fs).ceil() as u64).max(2 * chunk as u64);
        // Blocking sources hand over whole chunks; dropping ones what each read returns (see the
        // constant): their queue is bounded by `budget` samples, and by messages only loosely.
        let src_cap = if cfg.drop_when_behind {
            (budget as usize / QUEUE_MIN_CHUNK_SAMPLES).max(cap)
        } else {
            cap
        };
        Sizing {
            chunk,
            cap,
            budget,
            src_cap,
        }
    }
}

/// Prints the stats line every `every` until `done`.
fn print_stats(st: &Stats, done: &AtomicBool, every: Duration) {
    let mut prev = st.snapshot();
    let mut last = Instant::now();
    while !done.load(Ordering::Relaxed) {
        thread::sleep(Duration::from_millis(50));
        if last.elapsed() >= every {
            let now = st.snapshot();
            eprintln!("{}", now.line(&prev, last.elapsed().as_secs_f64()));
            prev = now;
            last = Instant::now();
        }
    }
}

/// The navigation thread's queues and shared figures.
struct NavLinks<'a> {
    rx: Receiver<NavMsg>,
    sink: &'a Sender<SinkMsg>,
    stats: &'a Stats,
    uav_newest: &'a AtomicU64,
}

/// What the navigation stage leaves: the navigator's counters and rejections (None without a
/// navigator) and the live GNSS watch (None for fixes from a file).
type NavOutcome = (
    Option<(Counters, Vec<Rejection>)>,
    Option<navigation::GnssWatchReport>,
);

/// The navigation stage (fed by the live GNSS source when `live`, else by the file's fixes): the base
/// rows of a file first (all of them released at once), then every message until the queue closes.
fn navigation_stage(
    (navigator, gnss, live): (Option<OnlineNavigator>, &[GnssFix], bool),
    base_rows: Vec<TrackRow>,
    file_base: bool,
    links: NavLinks,
) -> Result<NavOutcome> {
    let mut stage = if live {
        NavStage::new_live(navigator)
    } else {
        NavStage::new(navigator, gnss)
    };
    let stage = &mut stage;
    let mut watch = live.then(navigation::GnssWatch::default);
    for r in base_rows {
        stage.base(r);
    }
    if file_base {
        stage.advance_base(f64::INFINITY);
    }
    let r = nav_thread(
        stage,
        links.rx,
        links.sink,
        file_base,
        watch.as_mut(),
        links.stats,
        links.uav_newest,
    );
    let counters = stage
        .navigator_mut()
        .map(|n| (n.counters().clone(), n.rejections().to_vec()));
    r.map(|()| (counters, watch.map(|w| w.report())))
}

/// Every stage's end: a join error is a panic, the inner one the stage's own failure.
struct StageResults {
    src: Result<SourceResult>,
    acq: Result<Result<()>>,
    nav: Result<Result<NavOutcome>>,
    base: Option<Result<Result<()>>>,
    gnss: Option<Result<gnss_in::GnssInCounts>>,
    sink: Result<Result<()>>,
}

impl StageResults {
    /// The report's stage figures and the first error (in stage order; later ones are logged).
    fn into_report(self) -> (RunReport, Option<Error>) {
        let mut report = RunReport::default();
        let mut first_err: Option<Error> = None;
        let mut keep = |e: Error| {
            if first_err.is_none() {
                first_err = Some(e);
            } else {
                tracing::error!("{e}");
            }
        };
        match self.src {
            Ok(Ok((end, interrupted))) => {
                report.end = end;
                report.interrupted = interrupted;
            }
            Ok(Err(e)) | Err(e) => keep(e),
        }
        if let Err(e) = self.acq.and_then(|r| r) {
            keep(e);
        }
        match self.nav.and_then(|r| r) {
            Ok((counters, watch)) => {
                if let Some((c, rej)) = counters {
                    report.counters = Some(c);
                    report.rejections = rej;
                }
                if let Some(w) = watch {
                    report.gnss_live = Some(GnssLiveReport {
                        watch: w,
                        ..Default::default()
                    });
                }
            }
            Err(e) => keep(e),
        }
        match self.gnss {
            Some(Ok(counts)) => {
                if let Some(g) = &mut report.gnss_live {
                    g.input = counts;
                }
            }
            Some(Err(e)) => keep(e),
            None => {}
        }
        if let Some(Err(e)) = self.base.map(|r| r.and_then(|r| r)) {
            keep(e);
        }
        if let Err(e) = self.sink.and_then(|r| r) {
            keep(e);
        }
        (report, first_err)
    }
}

type SourceResult = Result<(Option<StreamEnd>, bool)>;

/// How the source fills its queue: samples queued now (the consumer subtracts what it takes) and
/// the most a dropping source lets queue up.
struct SourceQueue<'a> {
    drop_when_behind: bool,
    queued: &'a AtomicU64,
    budget: u64,
}

/// The consumer's end of the source queue.
struct Queue<'a> {
    rx: Receiver<Arc<Arrived>>,
    queued: &'a AtomicU64,
}

impl Queue<'_> {
    fn took(&self, a: &Arc<Arrived>) {
        self.queued
            .fetch_sub(a.chunk.samples.len() as u64, Ordering::Relaxed);
    }
    fn iter(&self) -> impl Iterator<Item = Arc<Arrived>> + '_ {
        self.rx.iter().inspect(|a| self.took(a))
    }
    /// What is queued now, without waiting.
    fn try_iter(&self) -> impl Iterator<Item = Arc<Arrived>> + '_ {
        self.rx.try_iter().inspect(|a| self.took(a))
    }
}

fn source_thread(
    mut source: Box<dyn SampleSource>,
    chunk: usize,
    tx: Sender<Arc<Arrived>>,
    q: SourceQueue<'_>,
    stats: &Stats,
    stop: &AtomicBool,
) -> SourceResult {
    let name = source.info().name.clone();
    let mut pending_gap = 0u64;
    loop {
        if stop.load(Ordering::Relaxed) {
            tracing::info!("{name}: stopped: flushing");
            return Ok((None, true));
        }
        let mut c = match source.next(chunk)? {
            Next::Chunk(c) => c,
            Next::End(e) => {
                match e {
                    StreamEnd::Eof => tracing::info!("{name}: end of stream"),
                    other => tracing::warn!("{name}: {other}"),
                }
                return Ok((Some(e), false));
            }
        };
        let n = c.samples.len() as u64;
        Stats::add(&stats.samples_in, n);
        Stats::add(&stats.chunks_in, 1);
        Stats::add(&stats.non_finite, c.non_finite);
        if let Some(g) = c.gap_before {
            Stats::add(&stats.source_gap_samples, g.samples);
        }
        if pending_gap > 0 {
            let before = c.gap_before.map_or(0, |g| g.samples);
            c.gap_before = Some(Gap {
                samples: before + pending_gap,
            });
        }
        let msg = Arc::new(Arrived {
            chunk: c,
            at: Instant::now(),
        });
        stats.started(msg.at);
        if q.drop_when_behind {
            // Counted before the send, so that the consumer's subtraction never runs ahead of it.
            let before = q.queued.fetch_add(n, Ordering::Relaxed);
            let sent = if before + n > q.budget {
                Err(TrySendError::Full(msg))
            } else {
                tx.try_send(msg)
            };
            if sent.is_err() {
                q.queued.fetch_sub(n, Ordering::Relaxed);
            }
            match sent {
                Ok(()) => pending_gap = 0,
                Err(TrySendError::Full(_)) => {
                    pending_gap += n;
                    Stats::add(&stats.dropped_chunks, 1);
                    Stats::add(&stats.dropped_samples, n);
                }
                Err(TrySendError::Disconnected(_)) => return Ok((None, false)),
            }
        } else {
            q.queued.fetch_add(n, Ordering::Relaxed);
            if tx.send(msg).is_err() {
                return Ok((None, false));
            }
        }
    }
}

#[allow(clippy::too_many_arguments)] // The thread's whole context; a struct would only rename it.
fn acquisition_thread<'scope, 'env>(
    s: &'scope thread::Scope<'scope, 'env>,
    cfg: &'env Config,
    info: &receiver::source::StreamInfo,
    rx: Queue<'_>,
    nav_tx: Sender<NavMsg>,
    cap: usize,
    stats: &'env Stats,
    cells_found: &Mutex<Vec<CellReport>>,
) -> Result<()> {
    let fs = info.sample_rate;
    let Some((mut cells, reports, mut collected, t0)) = search(cfg, info, &rx)? else {
        tracing::warn!("{}: no cell to track", info.name);
        let _ = nav_tx.send(NavMsg::Cells(0));
        return Ok(());
    };
    if cfg.live_start {
        let skipped = start_live(&mut cells, &mut collected, &rx, fs);
        Stats::add(&stats.skipped_samples, skipped);
        tracing::info!(
            "{}: live start: tracking from the newest samples, {skipped} samples queued during \
             acquisition skipped",
            info.name
        );
    }
    if let Ok(mut c) = cells_found.lock() {
        *c = reports;
    }
    Stats::add(&stats.cells, cells.len() as u64);
    let _ = nav_tx.send(NavMsg::Cells(cells.len()));
    let mut txs = Vec::new();
    let mut handles = Vec::new();
    let n_cells = cells.len() as u64;
    for (i, cell) in cells.iter().enumerate() {
        let stage = TrackingStage::new(&cfg.track, cell, fs, info.center_frequency, t0)
            .map_err(|e| Error::Invalid(format!("{}: PCI {}: {e}", info.name, cell.pci)))?;
        let (tx, crx) = bounded::<Feed>(cap);
        txs.push(tx);
        let ntx = nav_tx.clone();
        let name = info.name.clone();
        handles.push((
            cell.pci,
            s.spawn(move || cell_thread(i, n_cells, stage, crx, ntx, stats, &name)),
        ));
    }
    drop(nav_tx);
    fan_out(fs, collected, &rx, &txs);
    drop(txs);
    let mut err = None;
    for (pci, h) in handles {
        if h.join().is_err() && err.is_none() {
            err = Some(panicked(&format!("tracking (PCI {pci})")));
        }
    }
    err.map_or(Ok(()), Err)
}

/// What acquisition found: the cells to track, their reports, the chunks collected meanwhile and the
/// time of sample 0 (from the config or the first chunk).
type Found = (
    Vec<receiver::track::TrackCell>,
    Vec<CellReport>,
    Vec<Arc<Arrived>>,
    Timestamp,
);

/// Runs acquisition on the stream until it finds cells (searching window after window), or on what
/// there is when the stream ends first. None: no cell.
fn search(
    cfg: &Config,
    info: &receiver::source::StreamInfo,
    rx: &Queue<'_>,
) -> Result<Option<Found>> {
    let fs = info.sample_rate;
    let mut stage = AcquisitionStage::new(&cfg.acquire, fs, &info.name)?;
    let mut t0: Option<Timestamp> = cfg.start_time;
    let mut out: Option<AcqOutput> = None;
    for a in rx.iter() {
        if t0.is_none() {
            t0 = Some(
                a.chunk
                    .time
                    .add_seconds(-(a.chunk.first_sample as f64) / fs),
            );
        }
        match stage.process(a)? {
            AcqOutput::Collecting => {}
            AcqOutput::NoCell { window_start } => tracing::warn!(
                "{}: no trackable cell in the window from sample {window_start}: searching again",
                info.name
            ),
            found @ AcqOutput::Cells { .. } => {
                out = Some(found);
                break;
            }
        }
    }
    if out.is_none() {
        // The stream ended while collecting: search what there is.
        out = Some(stage.finish()?);
    }
    Ok(match out {
        Some(AcqOutput::Cells {
            cells,
            reports,
            collected,
        }) => Some((cells, reports, collected, t0.unwrap_or_default())),
        _ => None,
    })
}

/// Feeds every chunk, the collected ones first, to every cell's tracker through one shared window,
/// until the stream ends or a tracker is gone.
fn fan_out(fs: f64, collected: Vec<Arc<Arrived>>, rx: &Queue<'_>, txs: &[Sender<Feed>]) {
    let frame = (FRAME_S * fs).ceil() as usize;
    let mut shared = SharedWindow::new(
        SEGMENT_FRAMES as usize * frame,
        tracking::MAX_READ_FRAMES as usize * frame,
    )
    .with_gap_fill(tracking::GAP_FILL_MAX_FRAMES * frame as u64);
    let mut fan_out = |a: Arc<Arrived>| -> bool {
        // The chunk's samples are written once for all cells; the chunk itself is freed here.
        let seg = shared.push(a.chunk.first_sample, &a.chunk.samples);
        let feed = Feed {
            end: seg.end(),
            seg,
            first_sample: a.chunk.first_sample,
            gap_before: a.chunk.gap_before,
            at: a.at,
        };
        // Blocking: inside the pipeline, a slow tracker holds the fan-out back; only the source drops.
        // A tracker gone (it panicked, or navigation ended) ends the run: the stages flush and the
        // error is reported, rather than the others running on without it.
        let mut all = true;
        for tx in txs {
            all &= tx.send(feed.clone()).is_ok();
        }
        all
    };
    let mut alive = true;
    for a in collected {
        alive &= fan_out(a);
    }
    if alive {
        for a in rx.iter() {
            if !fan_out(a) {
                break;
            }
        }
    }
}

/// Live start: keeps only the newest chunk of those collected and queued while the window was
/// searched, and moves every cell's frame timing and SFN forward by whole frames to it. Returns the
/// samples skipped.
fn start_live(
    cells: &mut [receiver::track::TrackCell],
    collected: &mut Vec<Arc<Arrived>>,
    rx: &Queue<'_>,
    fs: f64,
) -> u64 {
    let mut newest = collected.pop();
    let mut skipped: u64 = collected.iter().map(|a| a.chunk.samples.len() as u64).sum();
    collected.clear();
    for a in rx.try_iter() {
        if let Some(old) = newest.replace(a) {
            skipped += old.chunk.samples.len() as u64;
        }
    }
    let Some(newest) = newest else {
        return skipped;
    };
    let from = newest.chunk.first_sample as f64;
    let frame = FRAME_S * fs;
    for c in cells.iter_mut() {
        let k = ((from - c.frame_start_sample) / frame).ceil().max(0.0);
        c.frame_start_sample += k * frame;
        c.sfn = ((u64::from(c.sfn) + k as u64) % SFN_PERIOD) as u16;
    }
    collected.push(newest);
    skipped
}

fn cell_thread(
    i: usize,
    n_cells: u64,
    mut stage: TrackingStage,
    rx: Receiver<Feed>,
    tx: Sender<NavMsg>,
    stats: &Stats,
    name: &str,
) {
    let mut caught_up = false;
    for (taken, a) in rx.iter().enumerate() {
        test_hooks::tracking_chunk(i, taken as u64);
        if let Some(g) = a.gap_before {
            tracing::warn!(
                "{name}: PCI {}: {} samples missing before sample {}",
                stage.pci(),
                g.samples,
                a.first_sample
            );
        }
        let out = stage.process(&a.seg, a.end);
        drop(a.seg);
        for ev in &out.events {
            match *ev {
                LockEvent::Locked {
                    pci,
                    frame_start_sample,
                } => {
                    Stats::add(&stats.cells_locked, 1);
                    Stats::add(&stats.locks, 1);
                    tracing::info!(pci, frame_start_sample, "locked");
                }
                LockEvent::Lost {
                    pci,
                    frame_start_sample,
                } => {
                    stats.cells_locked.fetch_sub(1, Ordering::Relaxed);
                    Stats::add(&stats.losses_of_lock, 1);
                    tracing::warn!(pci, frame_start_sample, "loss of lock");
                }
            }
        }
        for ev in &out.track_events {
            match *ev {
                TrackEvent::SfnMismatch { .. } => Stats::add(&stats.sfn_mismatches, 1),
                TrackEvent::SfnUnconfirmed {
                    pci,
                    frame_start_sample,
                } => {
                    Stats::add(&stats.sfn_unconfirmed, 1);
                    tracing::warn!(
                        pci,
                        frame_start_sample,
                        "SFN not confirmed by a MIB after re-acquisition: the frame count is kept"
                    );
                }
                // Variants added later: carried to the sink below like these.
                _ => {}
            }
        }
        Stats::add(&stats.pseudoranges, out.epochs.len() as u64);
        let msg = NavMsg::Epochs {
            cell: i,
            epochs: out.epochs,
            events: out.events,
            track_events: out.track_events,
            at: a.at,
            watermark_s: stage.watermark_s(),
        };
        if tx.send(msg).is_err() {
            return;
        }
        if !caught_up && rx.is_empty() && a.at.elapsed().as_secs_f64() < CAUGHT_UP_AGE_S {
            // The backlog queued while the first window was searched is worked off: steady state.
            caught_up = true;
            stats.caught_up(n_cells);
        }
    }
    if !stage.ever_locked() {
        tracing::warn!("{name}: PCI {} not found: never locked", stage.pci());
    }
    if stage.locked() {
        stats.cells_locked.fetch_sub(1, Ordering::Relaxed);
    }
    let _ = tx.send(NavMsg::CellDone(i));
}

/// Reads the live GNSS source until the run is done or stopped; a TCP source that is lost is dialled
/// again, a source that fails ends only this thread (the filter goes on with LTE, and says so).
/// Returns what the parser and the transport counted; the live figures go to `stats` as they change.
fn gnss_thread(
    mut transport: gnss_in::Transport,
    mut reader: gnss_in::GnssReader,
    tx: Sender<NavMsg>,
    done: &AtomicBool,
    stop: &AtomicBool,
    stats: &Stats,
) -> gnss_in::GnssInCounts {
    let counts = |reader: &gnss_in::GnssReader, transport: &gnss_in::Transport| {
        let mut c = reader.counts();
        c.tcp = transport.tcp_counts();
        c
    };
    let mut budgets = link_bounds::PeerBudgets::gnss();
    let mut rate_log = crate::rate_log::RateLog::default();
    let log_clock = Instant::now();
    while !done.load(Ordering::Relaxed) && !stop.load(Ordering::Relaxed) {
        let bytes = match transport.read() {
            Ok(b) => b,
            Err(e) => {
                tracing::warn!("GNSS: {e}: no more fixes from it");
                break;
            }
        };
        if transport.take_reconnected() {
            reader.restart_line();
        }
        if let Some(t) = transport.tcp_counts() {
            stats.gnss_redials.store(t.redials, Ordering::Relaxed);
        }
        if bytes.is_empty() {
            continue;
        }
        if !budgets.admit(transport.peer(), bytes.len() as u64, Instant::now()) {
            reader.count_over_rate(bytes.len());
            stats
                .gnss_over_rate_bytes
                .store(reader.counts().over_rate_bytes, Ordering::Relaxed);
            if rate_log.note(log_clock.elapsed().as_secs_f64()).is_some() {
                tracing::warn!(
                    peer = ?transport.peer(),
                    dropped_bytes = reader.counts().over_rate_bytes,
                    "GNSS: a peer sends more than {} B/s: its excess is dropped",
                    link_bounds::GNSS_MAX_BYTES_PER_S
                );
            }
            continue;
        }
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0.0, |d| d.as_secs_f64());
        let fixes = reader.process(&bytes, now);
        if let Some(sc) = reader.counts().mavlink.signing {
            stats.gnss_refused.store(sc.refused(), Ordering::Relaxed);
        }
        for f in fixes {
            if tx.send(NavMsg::Gnss(f)).is_err() {
                return counts(&reader, &transport);
            }
        }
    }
    counts(&reader, &transport)
}

fn nav_thread(
    stage: &mut NavStage,
    rx: Receiver<NavMsg>,
    sink: &Sender<SinkMsg>,
    file_base: bool,
    mut watch: Option<&mut navigation::GnssWatch>,
    stats: &Stats,
    uav_newest: &AtomicU64,
) -> Result<()> {
    let mut p = NavProgress::new(file_base);
    loop {
        let msg = match rx.recv_timeout(Duration::from_millis(POLL_MS)) {
            Ok(m) => Some(m),
            Err(RecvTimeoutError::Timeout) => None,
            Err(RecvTimeoutError::Disconnected) => {
                p.disconnected = true;
                None
            }
        };
        if let Some(m) = msg {
            if p.on_message(m, stage, sink, watch.as_deref_mut(), uav_newest)
                .is_err()
            {
                return Ok(());
            }
        }
        let (uav_wm, finished) = p.advance(stage, watch.as_deref_mut());
        let out = stage.poll()?;
        if p.forward(out, uav_wm, sink, stats).is_err() {
            return Ok(());
        }
        if finished {
            return Ok(());
        }
    }
}

/// The sink no longer listens: the navigation thread ends quietly (the sink reports its own error).
struct SinkGone;

/// Sends one message to the sink.
fn send(sink: &Sender<SinkMsg>, m: SinkMsg) -> std::result::Result<(), SinkGone> {
    sink.send(m).map_err(|_| SinkGone)
}

/// How far the navigation thread's inputs have come: the UAV's trackers, the base and the stream.
struct NavProgress {
    /// The number of tracked cells, once acquisition has said.
    cells: Option<usize>,
    /// Per cell, the time up to which its tracker has reported (+infinity once it is done).
    wms: Vec<f64>,
    /// The base's watermark (+infinity for a file base or an ended link).
    base_wm: f64,
    base_done: bool,
    /// The newest UAV row time.
    last_uav_t: f64,
    /// When the UAV side ended (its end message, or the queue closed).
    uav_done_at: Option<Instant>,
    uav_end: bool,
    /// The last progress time sent to the sink.
    last_progress: f64,
    disconnected: bool,
}

impl NavProgress {
    fn new(file_base: bool) -> NavProgress {
        NavProgress {
            cells: None,
            wms: Vec::new(),
            base_wm: if file_base {
                f64::INFINITY
            } else {
                f64::NEG_INFINITY
            },
            base_done: file_base,
            last_uav_t: f64::NEG_INFINITY,
            uav_done_at: None,
            uav_end: false,
            last_progress: f64::NEG_INFINITY,
            disconnected: false,
        }
    }

    /// Applies one message to the stage and the watermarks; lock and track events go straight on to
    /// the sink, and so do the GNSS fixes the navigator used.
    fn on_message(
        &mut self,
        msg: NavMsg,
        stage: &mut NavStage,
        sink: &Sender<SinkMsg>,
        watch: Option<&mut navigation::GnssWatch>,
        uav_newest: &AtomicU64,
    ) -> std::result::Result<(), SinkGone> {
        match msg {
            NavMsg::Cells(n) => {
                self.cells = Some(n);
                self.wms = vec![f64::NEG_INFINITY; n];
            }
            NavMsg::Epochs {
                cell,
                epochs,
                events,
                track_events,
                at,
                watermark_s,
            } => {
                for ev in events {
                    send(sink, SinkMsg::Lock(ev))?;
                }
                for ev in track_events {
                    send(sink, SinkMsg::Track(ev))?;
                }
                for e in epochs {
                    self.last_uav_t = self.last_uav_t.max(e.t.as_f64());
                    stage.uav(e, at);
                }
                uav_newest.store(self.last_uav_t.to_bits(), Ordering::Relaxed);
                if let Some(w) = self.wms.get_mut(cell) {
                    *w = w.max(watermark_s);
                }
            }
            NavMsg::CellDone(i) => {
                if let Some(w) = self.wms.get_mut(i) {
                    *w = f64::INFINITY;
                }
            }
            NavMsg::Base(b) => self.on_base(b, stage),
            NavMsg::UavEnd => self.uav_end = true,
            NavMsg::Gnss(f) => {
                let used = stage.live_gnss(f.fix);
                if let Some(w) = watch {
                    w.fix(f.fix.t_s, f.latency_s, used, Instant::now());
                }
                if used {
                    send(
                        sink,
                        SinkMsg::Gnss {
                            t_s: f.fix.t_s,
                            satellites: f.satellites,
                        },
                    )?;
                }
            }
            NavMsg::BaseGone => self.end_base(stage),
        }
        Ok(())
    }

    /// One line of the base link.
    fn on_base(&mut self, b: BaseLine, stage: &mut NavStage) {
        match b {
            BaseLine::Alive | BaseLine::AuthRequired { .. } => {}
            BaseLine::Hello {
                position, clock_m, ..
            } => {
                if let Some(n) = stage.navigator_mut() {
                    n.set_base_position(position);
                    n.set_base_clock_m(clock_m);
                }
            }
            BaseLine::Pr { .. } => {
                if let Some(r) = b.row() {
                    // Rows of one frame of several cells may come in either order: the base's
                    // progress lines carry the exact watermark; a row bounds it loosely.
                    stage.base(r);
                }
            }
            BaseLine::Progress { t_s } => {
                self.base_wm = self.base_wm.max(t_s);
                stage.advance_base(t_s);
            }
            BaseLine::End => self.end_base(stage),
        }
    }

    fn end_base(&mut self, stage: &mut NavStage) {
        self.base_done = true;
        self.base_wm = f64::INFINITY;
        stage.advance_base(f64::INFINITY);
    }

    /// Moves the stage's UAV and GNSS watermarks on, and finishes it once the UAV side has ended and
    /// the base has caught up (or had its time). Returns the UAV watermark and whether it finished.
    fn advance(
        &mut self,
        stage: &mut NavStage,
        watch: Option<&mut navigation::GnssWatch>,
    ) -> (f64, bool) {
        let uav_wm = match self.cells {
            Some(_) => self.wms.iter().copied().fold(f64::INFINITY, f64::min),
            None => f64::NEG_INFINITY,
        };
        let uav_done = self.uav_end || self.disconnected;
        if uav_done {
            self.uav_done_at.get_or_insert_with(Instant::now);
        }
        // Never +infinity before the end: that would also tell the navigator that every UAV row has
        // waited out its base (BASE_WAIT_S); past the last row is all that finished trackers mean.
        // -infinity (a tracker that has not reported yet) holds the watermark where it is: advancing
        // past the other cells' rows let a late first row arrive before the filter's time (a race
        // that failed stream_from_a_capture_file_equals_offline_navigate on a loaded machine).
        let adv = if uav_wm == f64::INFINITY {
            self.last_uav_t + navigator::navigate::EPOCH_GROUP_S
        } else {
            uav_wm
        };
        stage.advance_uav(adv);
        if let Some(w) = watch {
            if let Some(t) = w.silence(adv, Instant::now()) {
                stage.advance_gnss(t);
            }
        }
        let base_caught_up = self.base_done
            || self.base_wm > self.last_uav_t + navigator::navigate::EPOCH_GROUP_S
            || self
                .uav_done_at
                .is_some_and(|t| t.elapsed().as_secs_f64() > BASE_CATCH_UP_S);
        let finished = uav_done && base_caught_up;
        if finished {
            stage.finish();
        }
        (uav_wm, finished)
    }

    /// Sends the stage's output on: pseudoranges, the progress when the UAV watermark moved, then
    /// the navigation epochs (their latency into the statistics).
    fn forward(
        &mut self,
        out: navigation::NavOutput,
        uav_wm: f64,
        sink: &Sender<SinkMsg>,
        stats: &Stats,
    ) -> std::result::Result<(), SinkGone> {
        for e in out.pseudoranges {
            send(sink, SinkMsg::Pr(e))?;
        }
        if uav_wm.is_finite() && uav_wm > self.last_progress {
            self.last_progress = uav_wm;
            send(sink, SinkMsg::Progress(uav_wm))?;
        }
        for (e, lat) in out.nav {
            if let Some(l) = lat {
                stats.latency(l);
            }
            Stats::add(&stats.nav_epochs, 1);
            send(sink, SinkMsg::Nav(Box::new(e)))?;
        }
        Ok(())
    }
}

fn sink_thread(mut sink: Box<dyn Sink>, rx: Receiver<SinkMsg>, _stats: &Stats) -> Result<()> {
    let mut result = Ok(());
    for m in rx.iter() {
        if result.is_err() {
            continue;
        }
        let r = match &m {
            SinkMsg::Pr(e) => sink.pseudorange(e),
            SinkMsg::Lock(ev) => sink.lock_event(ev),
            SinkMsg::Track(ev) => sink.track_event(ev),
            SinkMsg::Nav(e) => sink.nav(e),
            SinkMsg::Progress(t) => sink.progress(*t),
            SinkMsg::Gnss { t_s, satellites } => sink.gnss(*t_s, *satellites),
        };
        if let Err(e) = r {
            // Keep draining so that upstream never blocks on a dead sink; report the first error.
            if result.is_ok() {
                tracing::error!("sink: {e}");
                result = Err(e);
            }
        }
    }
    let f = sink.finish();
    result.and(f)
}
