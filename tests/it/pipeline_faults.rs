//! The pipeline under faults: a sink that stalls for 2 s while a live source keeps delivering in real
//! time (the source must keep up, drop whole chunks, count them, and the pipeline recover), and a stop
//! request (what Ctrl-C sets) that must flush the outputs; a live source whose reads are short (a
//! TCP stream) must get the whole queue length in samples; and the live start.

use cellnav::pipeline::sink::Sink;
use cellnav::pipeline::{self, Config};
use navigator::navigate::NavEpoch;
use receiver::iq::{Datatype, SampleChunk};
use receiver::source::{Next, SampleSource, StreamEnd, StreamInfo};
use receiver::time::Timestamp;
use receiver::track::Epoch;
use receiver::Complex32;
use std::path::Path;
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const FS: f64 = 1.92e6;

/// A synthetic one-cell capture at 1.92 Msps, in memory.
fn capture(dir: &Path, ms: u32) -> Vec<Complex32> {
    let name = dir.join("cap");
    let out = Command::new(env!("CARGO_BIN_EXE_cellnav"))
        .args(["synth", "--out", &name.display().to_string()])
        .args([
            "--cell",
            "pci=101,n_rb=6,delay=3.5",
            "--rate",
            "1.92e6",
            "--snr-db",
            "20",
        ])
        .args([
            "--duration-ms",
            &ms.to_string(),
            "--seed",
            "3",
            "--freq",
            "1955e6",
        ])
        .args(["--datetime", "2026-12-01T12:00:00Z"])
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "synth: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    receiver::iq::read_capture(&dir.join("cap.sigmf-meta"))
        .expect("reads")
        .1
}

/// A live source: delivers the samples at their real-time pace, never waiting for the pipeline.
#[derive(Debug)]
struct Paced {
    x: Vec<Complex32>,
    pos: usize,
    start: Option<Instant>,
    info: StreamInfo,
    stop_at: Option<usize>,
    stop: Arc<AtomicBool>,
    /// Samples per read at most (a TCP read returns what the socket holds, often far under a chunk).
    read_max: usize,
    /// Deliver at real-time pace (false: as fast as asked, a backlog arriving at once).
    paced: bool,
}

impl SampleSource for Paced {
    fn info(&self) -> &StreamInfo {
        &self.info
    }
    fn next(&mut self, max: usize) -> receiver::Result<Next> {
        if self.pos >= self.x.len() {
            return Ok(Next::End(StreamEnd::Eof));
        }
        let t0 = *self.start.get_or_insert_with(Instant::now);
        let n = max.min(self.read_max).min(self.x.len() - self.pos);
        let due = Duration::from_secs_f64((self.pos + n) as f64 / FS);
        if let Some(w) = due.checked_sub(t0.elapsed()).filter(|_| self.paced) {
            std::thread::sleep(w);
        }
        if self.stop_at.is_some_and(|s| self.pos >= s) {
            self.stop.store(true, Ordering::Relaxed);
        }
        let c = SampleChunk {
            first_sample: self.pos as u64,
            time: Timestamp::new(1_796_126_400, 0.0).at_sample(self.pos as u64, FS),
            gap_before: None,
            non_finite: 0,
            samples: self.x[self.pos..self.pos + n].to_vec(),
        };
        self.pos += n;
        Ok(Next::Chunk(c))
    }
}

/// Collects rows; sleeps once for `stall` at the row number `stall_at`.
struct Collect {
    rows: Arc<Mutex<Vec<Epoch>>>,
    stall_at: usize,
    stall: Duration,
    finished: Arc<AtomicBool>,
}

impl Collect {
    /// A sink that never stalls, collecting into `rows`.
    fn unstalled(rows: &Arc<Mutex<Vec<Epoch>>>) -> Self {
        Collect {
            rows: rows.clone(),
            stall_at: usize::MAX,
            stall: Duration::ZERO,
            finished: Arc::new(AtomicBool::new(false)),
        }
    }
}

impl Sink for Collect {
    fn pseudorange(&mut self, e: &Epoch) -> cellnav::Result<()> {
        let mut r = self.rows.lock().expect("lock");
        r.push(e.clone());
        if r.len() == self.stall_at {
            drop(r);
            std::thread::sleep(self.stall);
        }
        Ok(())
    }
    fn nav(&mut self, _e: &NavEpoch) -> cellnav::Result<()> {
        Ok(())
    }
    fn finish(&mut self) -> cellnav::Result<()> {
        self.finished.store(true, Ordering::Relaxed);
        Ok(())
    }
}

fn source(x: Vec<Complex32>, stop_at: Option<usize>, stop: Arc<AtomicBool>) -> Box<Paced> {
    Box::new(Paced {
        x,
        pos: 0,
        start: None,
        info: StreamInfo {
            name: "paced".into(),
            sample_rate: FS,
            center_frequency: Some(1955e6),
            datatype: Datatype::Cf32Le,
            live: true,
        },
        stop_at,
        stop,
        read_max: usize::MAX,
        paced: true,
    })
}

#[test]
fn a_stalled_sink_leaves_the_live_source_keeping_up_with_drops_counted_and_recovery() {
    let dir = tempfile::tempdir().expect("tempdir");
    // 8 s: acquisition (up to ~2 s on a loaded 2-core machine, while the live source drops), the
    // 2 s stall, and seconds after it to show the recovery.
    let x = capture(dir.path(), 8000);
    let n = x.len() as u64;
    let rows = Arc::new(Mutex::new(Vec::new()));
    let finished = Arc::new(AtomicBool::new(false));
    let sink = Collect {
        rows: rows.clone(),
        stall_at: 30,
        stall: Duration::from_secs(2),
        finished: finished.clone(),
    };
    let cfg = Config {
        // Queues far shorter than the stall: the stall must reach the source.
        buffer_s: 0.2,
        sink_queue: 8,
        drop_when_behind: true,
        stats_every: None,
        ..Config::default()
    };
    let stop = Arc::new(AtomicBool::new(false));
    let t = Instant::now();
    let rep = pipeline::run(
        source(x, None, stop.clone()),
        &cfg,
        None,
        Box::new(sink),
        stop,
    )
    .expect("runs");
    let wall = t.elapsed().as_secs_f64();
    let s = &rep.stats;
    println!("{s:?}, wall {wall:.2} s");
    // The source read everything at its own pace: it was never held back by the stall.
    assert_eq!(s.samples_in, n);
    assert!(wall < 8.0 + 1.5, "the run took {wall} s for 8 s of samples");
    // Whole chunks were dropped and counted: at least half the 2 s stall's worth of samples.
    assert!(
        s.dropped_chunks > 0 && s.dropped_samples as f64 > 1.0 * FS,
        "{s:?}"
    );
    assert!(finished.load(Ordering::Relaxed), "sink not flushed");
    // Recovery: the cell is tracked again, every frame, through the last 1.5 s of the capture.
    let rows = rows.lock().expect("lock");
    let t0 = 1_796_126_400.0;
    let mut per_s = [0usize; 9];
    for e in rows.iter().filter(|e| e.pci == 101) {
        per_s[((e.t.as_f64() - t0) as usize).min(8)] += 1;
    }
    let tail: Vec<&Epoch> = rows
        .iter()
        .filter(|e| e.pci == 101 && e.t.as_f64() - t0 > 6.5)
        .collect();
    let unlocked: Vec<f64> = tail
        .iter()
        .filter(|e| !e.locked)
        .map(|e| e.t.as_f64() - t0)
        .collect();
    println!("PCI 101 rows per second {per_s:?}; unlocked in the last 1.5 s at {unlocked:?}");
    assert!(
        tail.len() >= 140,
        "{} of 150 frames in the last 1.5 s",
        tail.len()
    );
    assert!(unlocked.is_empty(), "not re-locked");
}

#[test]
fn a_stop_request_flushes_the_outputs_and_ends_cleanly() {
    let dir = tempfile::tempdir().expect("tempdir");
    let x = capture(dir.path(), 1500);
    let rows = Arc::new(Mutex::new(Vec::new()));
    let finished = Arc::new(AtomicBool::new(false));
    let sink = Collect {
        rows: rows.clone(),
        stall_at: usize::MAX,
        stall: Duration::ZERO,
        finished: finished.clone(),
    };
    let cfg = Config {
        stats_every: None,
        drop_when_behind: true,
        ..Config::default()
    };
    let stop = Arc::new(AtomicBool::new(false));
    // Stop at 1.0 s of 1.5 s.
    let src = source(x, Some(FS as usize), stop.clone());
    let rep = pipeline::run(src, &cfg, None, Box::new(sink), stop).expect("runs");
    assert!(rep.interrupted);
    assert!(finished.load(Ordering::Relaxed), "sink not flushed");
    let rows = rows.lock().expect("lock");
    let t0 = 1_796_126_400.0;
    let last = rows.last().map_or(0.0, |e| e.t.as_f64() - t0);
    // Every frame read before the stop came out (nothing held back in the queues).
    assert!(last > 0.9 && last < 1.1, "last row at {last} s");
    assert!(rows.len() > 80, "{} rows", rows.len());
}

#[test]
fn short_reads_of_a_live_source_get_the_whole_queue_length_in_samples() {
    let dir = tempfile::tempdir().expect("tempdir");
    // 1.5 s arriving at once in reads of 1024 samples (the 4 ms chunk is 7680): it fits the 2 s
    // queue. Counted in messages of a whole chunk, the queue held 0.27 s and dropped the rest.
    let x = capture(dir.path(), 1500);
    let rows = Arc::new(Mutex::new(Vec::new()));
    let sink = Collect::unstalled(&rows);
    let cfg = Config {
        stats_every: None,
        drop_when_behind: true,
        ..Config::default()
    };
    let stop = Arc::new(AtomicBool::new(false));
    let mut src = source(x, None, stop.clone());
    src.read_max = 1024;
    src.paced = false;
    let rep = pipeline::run(src, &cfg, None, Box::new(sink), stop).expect("runs");
    let s = &rep.stats;
    println!("{s:?}");
    assert_eq!(s.dropped_samples, 0, "{s:?}");
    assert_eq!(s.samples_in, (1.5 * FS) as u64);
    // Every frame of the capture is tracked (the last may lack the samples after it).
    let n = rows.lock().expect("lock").len();
    assert!(n >= 148, "{n} rows of 150 frames");
}

#[test]
fn a_live_start_skips_the_acquisition_backlog_and_keeps_the_frame_timing_and_sfn() {
    let dir = tempfile::tempdir().expect("tempdir");
    let x = capture(dir.path(), 2000);
    let run = |live_start: bool| {
        let rows = Arc::new(Mutex::new(Vec::new()));
        let sink = Collect::unstalled(&rows);
        let cfg = Config {
            stats_every: None,
            drop_when_behind: true,
            live_start,
            ..Config::default()
        };
        let stop = Arc::new(AtomicBool::new(false));
        let rep = pipeline::run(
            source(x.clone(), None, stop.clone()),
            &cfg,
            None,
            Box::new(sink),
            stop,
        )
        .expect("runs");
        let rows = rows.lock().expect("lock").clone();
        (rep, rows)
    };
    let (full_rep, full) = run(false);
    let (live_rep, live) = run(true);
    println!(
        "full: {:?}\nlive start: {:?}",
        full_rep.stats, live_rep.stats
    );
    assert_eq!(full_rep.stats.skipped_samples, 0);
    assert_eq!(live_rep.stats.dropped_samples, 0, "{:?}", live_rep.stats);
    // The backlog: at least the 200 ms window that was searched, skipped and counted.
    assert!(
        live_rep.stats.skipped_samples as f64 >= 0.2 * FS,
        "{:?}",
        live_rep.stats
    );
    let first = live.first().expect("live-start rows");
    assert!(
        first.frame_start_sample >= live_rep.stats.skipped_samples as f64 - FS * 0.01,
        "the first row (sample {}) is inside the skipped backlog",
        first.frame_start_sample
    );
    // Every locked row after the start matches the full run's row of the same frame: same SFN at
    // the same frame start (to 0.1 sample once the loops settled, five frames in) and no gaps.
    let locked: Vec<&Epoch> = live.iter().filter(|e| e.locked).skip(5).collect();
    assert!(locked.len() > 100, "{} locked rows", locked.len());
    for e in &locked {
        let twin = full
            .iter()
            .find(|f| (f.frame_start_sample - e.frame_start_sample).abs() < 1000.0)
            .unwrap_or_else(|| panic!("no full-run row at sample {}", e.frame_start_sample));
        assert_eq!(twin.sfn, e.sfn, "SFN at sample {}", e.frame_start_sample);
        assert!(
            (twin.frame_start_sample - e.frame_start_sample).abs() < 0.1,
            "frame start {} vs {}",
            e.frame_start_sample,
            twin.frame_start_sample
        );
    }
    let last = live.last().expect("rows");
    let frames = ((last.frame_start_sample - first.frame_start_sample) / (0.01 * FS)).round();
    assert!(
        live.len() as f64 >= frames,
        "{} rows over {frames} frames",
        live.len()
    );
}
