//! The signal level: a receiver's I/Q synthesised block by block (every tower through its ray-traced
//! channel, white noise from the link budget), then exactly the path a real capture takes: blind
//! acquisition over the first frames, then one tracker per acquired cell, streamed through a sliding
//! window (constant memory), giving the `track` rows the navigator pairs and filters.

use super::channel::{RayChannel, Receiver};
use super::flight::ClockTrack;
use super::measurement::TowerRadio;
use crate::error::{Error, Result};
use ::channel::RayTracer;
use navigator::track::TrackRow;
use num_complex::Complex32;
use receiver::acquire::{acquire, AcquireConfig, CellReport};
use receiver::iq::SampleChunk;
use receiver::synth::{build, lte_source, Awgn, CellSpec, StaticChannel, SynthCell, Synthesizer};
use receiver::time::Timestamp;
use receiver::track::buffer::SampleWindow;
use receiver::track::offline::serve_earliest;
use receiver::track::{CellTracker, TrackCell, TrackConfig};
use std::sync::Arc;

/// Capture searched by the acquisition before tracking starts, ms: 80 ms is 8 PBCH frames (two full
/// MIB periods of 40 ms, TS 36.211 6.6), enough to soft-combine the MIB and integrate 16 PSS.
pub const ACQUISITION_MS: f64 = 80.0;

/// One capture to synthesise and receive.
#[derive(Debug, Clone)]
pub struct CaptureSpec {
    pub towers: Vec<TowerRadio>,
    pub rx: Receiver,
    pub clock: Arc<ClockTrack>,
    pub duration_s: f64,
    pub carrier_hz: f64,
    pub snr_db_at_reference: f64,
    pub reference_distance_m: f64,
    /// Capture start, whole UNIX seconds (frames align to it).
    pub t0_s: i64,
    pub seed: u64,
}

/// Where a capture's time went, s of one thread: synthesis (the towers' signals through their ray-traced
/// channels, and the noise), the blind acquisition, and tracking (every tracker's frames).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct PhaseTimes {
    pub synthesis_s: f64,
    pub acquisition_s: f64,
    pub tracking_s: f64,
}

impl std::ops::AddAssign for PhaseTimes {
    fn add_assign(&mut self, o: PhaseTimes) {
        self.synthesis_s += o.synthesis_s;
        self.acquisition_s += o.acquisition_s;
        self.tracking_s += o.tracking_s;
    }
}

/// What a capture gave.
#[derive(Debug, Clone, Default)]
pub struct CaptureResult {
    pub rows: Vec<TrackRow>,
    pub acquired: Vec<u16>,
    pub samples: u64,
    pub sample_rate: f64,
    pub elapsed_s: f64,
    pub phases: PhaseTimes,
}

/// The capture rate: the widest tower's standard rate.
pub fn sample_rate(towers: &[TowerRadio]) -> Result<f64> {
    let n_rb = towers.iter().map(|t| t.n_rb).max().unwrap_or(6);
    Ok(receiver::lte::Numerology::new(n_rb, receiver::lte::CyclicPrefix::Normal)?.sample_rate_hz())
}

fn cell_spec(t: &TowerRadio) -> CellSpec {
    CellSpec::new(t.pci, t.n_rb)
}

/// Noise per sample for the link budget: the per-RE power of a unit-amplitude cell in free space at the
/// reference distance, over 10^(SNR/10).
fn noise_variance(spec: &CaptureSpec, fs: f64) -> Result<f64> {
    let t = spec
        .towers
        .first()
        .ok_or_else(|| Error::Invalid("replay: no tower".into()))?;
    let mut src = lte_source(&cell_spec(t), build::cell_seed(spec.seed, t.pci))?;
    let mut ch = StaticChannel::los(0.0);
    let weights = vec![Complex32::new(1.0, 0.0)];
    let p = build::re_power(src.as_mut(), &mut ch, 1.0, &weights, 0, fs);
    Ok(p / 10f64.powf(spec.snr_db_at_reference / 10.0))
}

/// One synthesised cell per tower, each through its own ray-traced channel to the receiver's track.
fn synth_cells(spec: &CaptureSpec, tracer: &Arc<RayTracer>, sfn0: u16) -> Result<Vec<SynthCell>> {
    let mut cells = Vec::with_capacity(spec.towers.len());
    for t in &spec.towers {
        let ch = RayChannel::new(
            tracer.clone(),
            t.pos,
            spec.rx.clone(),
            spec.clock.clone(),
            t.clock_offset_s,
            spec.carrier_hz,
            spec.reference_distance_m,
        );
        cells.push(SynthCell {
            source: lte_source(&cell_spec(t), build::cell_seed(spec.seed, t.pci))?,
            channel: Box::new(ch),
            amplitude: 10f64.powf(t.power_db / 20.0) as f32,
            port_weights: vec![Complex32::new(1.0, 0.0)],
            rotation_hz: 0.0,
            sfn: sfn0,
        });
    }
    Ok(cells)
}

/// A tracker for every acquired cell that is one of the towers and has its SFN (the towers' PCIs
/// tracked, in acquisition order); a cell that is no tower is logged and ignored.
fn trackers_for(
    spec: &CaptureSpec,
    reports: &[CellReport],
    fs: f64,
    t0: Timestamp,
) -> Result<(Vec<CellTracker>, Vec<u16>)> {
    let cfg = TrackConfig::default();
    let mut trackers = Vec::new();
    let mut acquired = Vec::new();
    for r in reports {
        if !spec.towers.iter().any(|t| t.pci == r.pci) {
            tracing::warn!(
                "replay: acquisition reported PCI {}, which is no tower: ignored",
                r.pci
            );
            continue;
        }
        if let Some(tc) = TrackCell::from_acquired(r) {
            acquired.push(r.pci);
            trackers.push(CellTracker::new(&cfg, &tc, fs, Some(spec.carrier_hz), t0)?);
        }
    }
    Ok((trackers, acquired))
}

/// Synthesises the capture and runs acquisition and tracking on it; `progress(done, total)` in samples.
pub fn run_capture(
    spec: &CaptureSpec,
    tracer: &Arc<RayTracer>,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<CaptureResult> {
    let started = std::time::Instant::now();
    let fs = sample_rate(&spec.towers)?;
    let fft = receiver::synth::capture_fft_size(fs)?;
    let sfn0 = (spec.t0_s * 100).rem_euclid(1024) as u16;
    let cells = synth_cells(spec, tracer, sfn0)?;
    let total = (spec.duration_s * fs).ceil() as u64;
    let noise = Awgn::new(noise_variance(spec, fs)?, build::noise_seed(spec.seed));
    let mut synth = Synthesizer::new(fs, fft, 0, total, cells, Some(noise))?;
    let t0 = Timestamp::new(spec.t0_s, 0.0);
    let mut block = Vec::with_capacity(synth.block_len());
    // Acquisition on the first frames, kept in memory once.
    let acq_len = ((ACQUISITION_MS * 1e-3 * fs) as u64).min(total);
    let mut win = SampleWindow::new();
    let mut emitted = 0u64;
    let push = |win: &mut SampleWindow, block: &[Complex32], emitted: &mut u64| {
        win.push(&SampleChunk {
            first_sample: *emitted,
            time: t0.at_sample(*emitted, fs),
            gap_before: None,
            non_finite: 0,
            samples: block.to_vec(),
        });
        *emitted += block.len() as u64;
    };
    let mut phases = PhaseTimes::default();
    let clock = std::time::Instant::now();
    while emitted < acq_len && synth.next_block(&mut block)? {
        push(&mut win, &block, &mut emitted);
    }
    phases.synthesis_s += clock.elapsed().as_secs_f64();
    let clock = std::time::Instant::now();
    let acfg = AcquireConfig {
        max_cells: spec.towers.len().max(1),
        max_window_ms: ACQUISITION_MS,
        ..AcquireConfig::default()
    };
    let head = win.slice(0, emitted).unwrap_or(&[]);
    let reports = acquire(head, fs, &acfg)?;
    phases.acquisition_s += clock.elapsed().as_secs_f64();
    let (mut trackers, acquired) = trackers_for(spec, &reports, fs, t0)?;
    let mut rows = Vec::new();
    let mut eof = false;
    loop {
        let clock = std::time::Instant::now();
        if let Some((epoch, _event)) = serve_earliest(&mut trackers, &mut win) {
            phases.tracking_s += clock.elapsed().as_secs_f64();
            if let Some(e) = epoch {
                rows.push(crate::pipeline::navigation::track_row(&e));
            }
            continue;
        }
        if eof || trackers.is_empty() {
            break;
        }
        let clock = std::time::Instant::now();
        let more = synth.next_block(&mut block)?;
        if more {
            push(&mut win, &block, &mut emitted);
        }
        phases.synthesis_s += clock.elapsed().as_secs_f64();
        if more {
            if emitted % (fs as u64 / 10).max(1) < block.len() as u64 {
                progress(emitted, total);
            }
        } else {
            eof = true;
        }
    }
    progress(total, total);
    Ok(CaptureResult {
        rows,
        acquired,
        samples: emitted,
        sample_rate: fs,
        elapsed_s: started.elapsed().as_secs_f64(),
        phases,
    })
}
