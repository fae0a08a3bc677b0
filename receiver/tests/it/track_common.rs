//! Helpers of the tracking tests: synthetic captures (with the synthesiser's own channels or a
//! test's time-varying one) and tracking from the truth, without an acquisition in between.
#![allow(dead_code)]

use num_complex::Complex32;
use receiver::synth::build::{cell_seed, noise_seed, port_weights};
use receiver::synth::config::OutputDatatype;
use receiver::synth::{
    build, lte_source, Awgn, CellSpec, Channel, SynthCell, SynthConfig, Synthesizer, Truth,
};
use receiver::time::Timestamp;
use receiver::track::{CellTracker, Epoch, LockEvent, TrackCell, TrackConfig, TrackEvent};

/// A config of one or more cells, cf32, no carrier phase.
pub fn config(
    cells: Vec<CellSpec>,
    duration_ms: f64,
    snr_db: Option<f64>,
    fc: Option<f64>,
) -> SynthConfig {
    SynthConfig {
        sample_rate: None,
        duration_ms,
        snr_db,
        seed: 7,
        center_frequency: fc,
        datetime: None,
        start_offset: 0,
        datatype: OutputDatatype::Cf32,
        carrier_phase: false,
        cells,
    }
}

/// A cell of `n_rb` (one port) at a bulk delay of `delay` samples.
pub fn cell(pci: u16, n_rb: u16, delay: f64) -> CellSpec {
    CellSpec {
        pci,
        n_rb,
        ports: 1,
        power_db: 0.0,
        delay,
        cfo: 0.0,
        sfn: 0,
        doppler: 0.0,
        cp: receiver::lte::numerology::CyclicPrefix::Normal,
        port_weights: None,
        taps: Vec::new(),
    }
}

/// The whole capture of `cfg` in memory, and its truth.
pub fn synth(cfg: &SynthConfig) -> (Vec<Complex32>, Truth) {
    receiver::synth::generate(cfg, "track-test").expect("valid synth config")
}

/// The streaming synthesiser of `cfg` with cell `i`'s channel replaced by `channel` (its rotation
/// stays the spec's cfo + doppler; the noise level is the one the static channel would give).
pub fn engine_with_channel(
    cfg: &SynthConfig,
    i: usize,
    channel: Box<dyn Channel>,
) -> (Synthesizer, Truth) {
    let built = build(cfg, "track-test", &mut |spec, seed| lte_source(spec, seed)).expect("valid");
    let fs = built.truth.sample_rate;
    let fft = (fs / 15e3).round() as usize;
    let mut channel = Some(channel);
    let cells: Vec<SynthCell> = cfg
        .cells
        .iter()
        .enumerate()
        .map(|(k, c)| SynthCell {
            source: lte_source(c, cell_seed(cfg.seed, c.pci)).expect("valid cell"),
            channel: if k == i {
                channel.take().expect("one replacement")
            } else {
                Box::new(receiver::synth::build::cell_channel(
                    c,
                    fs,
                    cfg.center_frequency,
                    cfg.carrier_phase,
                ))
            },
            amplitude: 10f64.powf(c.power_db / 20.0) as f32,
            port_weights: port_weights(c),
            rotation_hz: c.cfo + c.doppler,
            sfn: c.sfn,
        })
        .collect();
    let noise = built
        .noise_variance
        .map(|v| Awgn::new(v, noise_seed(cfg.seed)));
    let s = Synthesizer::new(fs, fft, cfg.start_offset, built.truth.samples, cells, noise)
        .expect("valid engine");
    (s, built.truth)
}

/// One frame of one tracker: its epoch (None: no measurement) and lock event.
pub type Frame = (Option<Epoch>, Option<LockEvent>);
/// A tracker's other event, with the index of the frame it came with.
pub type FrameEvent = (usize, TrackEvent);

/// Streams `synth` block by block through one tracker per cell in `cells` (constant memory, as the
/// CLI does): every frame's outcome per tracker, in order.
pub fn track_stream(
    synth: &mut Synthesizer,
    fs: f64,
    fc: Option<f64>,
    cells: &[TrackCell],
    cfg: &TrackConfig,
) -> Vec<Vec<Frame>> {
    track_stream_events(synth, fs, fc, cells, cfg).0
}

/// [`track_stream`], and each tracker's other events with the index of the frame they came with.
pub fn track_stream_events(
    synth: &mut Synthesizer,
    fs: f64,
    fc: Option<f64>,
    cells: &[TrackCell],
    cfg: &TrackConfig,
) -> (Vec<Vec<Frame>>, Vec<Vec<FrameEvent>>) {
    let mut events: Vec<Vec<FrameEvent>> = vec![Vec::new(); cells.len()];
    let mut trackers: Vec<CellTracker> = cells
        .iter()
        .map(|c| CellTracker::new(cfg, c, fs, fc, Timestamp::default()).expect("valid tracker"))
        .collect();
    let mut out: Vec<Vec<Frame>> = vec![Vec::new(); cells.len()];
    let (mut start, mut data) = (0u64, Vec::<Complex32>::new());
    let mut block = Vec::new();
    let mut more = true;
    while more {
        more = synth.next_block(&mut block).expect("synthesises");
        data.extend_from_slice(&block);
        let end = start + data.len() as u64;
        for ((t, o), ev) in trackers
            .iter_mut()
            .zip(out.iter_mut())
            .zip(events.iter_mut())
        {
            while t.needs().1 <= end {
                let a = t.needs().0.max(start);
                let off = usize::try_from(a - start).expect("in the buffer");
                o.push(t.process_frame(&data[off..], a));
                let i = o.len() - 1;
                ev.extend(t.take_events().into_iter().map(|e| (i, e)));
            }
        }
        if let Some(lo) = trackers.iter().map(|t| t.needs().0).min() {
            let n = usize::try_from(lo.saturating_sub(start))
                .expect("small")
                .min(data.len());
            data.drain(..n);
            start += n as u64;
        }
    }
    (out, events)
}

/// The tracker's start for truth cell `i` of `truth`, with the given timing and carrier errors.
pub fn start_from_truth(truth: &Truth, i: usize, dt_samples: f64, cfo_hz: f64) -> TrackCell {
    let c = &truth.cells[i];
    TrackCell {
        pci: c.pci,
        n_rb: c.n_rb,
        ports: c.ports,
        cp: receiver::lte::numerology::CyclicPrefix::Normal,
        frame_start_sample: c.frame_start_sample + dt_samples,
        sfn: c.sfn_at_frame_start,
        cfo_hz,
    }
}

/// Tracks `cell` through `x`; every frame's outcome in order (None: no measurement).
pub fn track_frames(
    x: &[Complex32],
    fs: f64,
    fc: Option<f64>,
    cell: &TrackCell,
    cfg: &TrackConfig,
) -> Vec<Option<Epoch>> {
    let mut t = CellTracker::new(cfg, cell, fs, fc, Timestamp::default()).expect("valid tracker");
    let mut out = Vec::new();
    while usize::try_from(t.needs().1).unwrap_or(usize::MAX) <= x.len() {
        out.push(t.process_frame(x, 0).0);
    }
    out
}
