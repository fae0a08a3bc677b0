//! From a validated [`SynthConfig`] to a running [`Synthesizer`] and its [`Truth`]: per-cell channels,
//! powers, the noise level that the per-RE SNR definition asks for, and the truth of every cell.

use super::channel::{Channel, Path, StaticChannel};
use super::config::{CellSpec, SynthConfig};
use super::engine::{SynthCell, Synthesizer};
use super::noise::Awgn;
use super::source::GridSource;
use super::truth::{
    first_frame_start, Truth, TruthCell, TruthTap, FRAME_START_NOTE, SNR_DEFINITION,
};
use crate::lte::{Numerology, ResourceGrid};
use crate::{Complex32, Result};
use num_complex::Complex64;

pub use super::config::capture_fft_size;

/// A synthesiser ready to stream, with what the writer and the truth file need.
#[derive(Debug)]
pub struct BuiltSynth {
    pub synth: Synthesizer,
    pub truth: Truth,
    /// Noise variance per sample = noise power per subcarrier (unitary FFT); None when clean.
    pub noise_variance: Option<f64>,
    /// Expected mean power of a capture sample (signals + noise): sets the int16 scale.
    pub mean_sample_power: f64,
    /// Per-RE power of each cell (mean |X_k|^2 over its occupied subcarriers, after its channel).
    pub re_power: Vec<f64>,
}

/// Makes a cell's grid source from its spec and a seed. Called twice per cell (power pre-pass, capture).
pub type SourceFactory<'a> = dyn FnMut(&CellSpec, u64) -> Result<Box<dyn GridSource>> + 'a;

/// The seed of cell `pci`'s grid filler, derived from the capture's seed.
pub fn cell_seed(seed: u64, pci: u16) -> u64 {
    seed ^ (u64::from(pci) + 1).wrapping_mul(0xD6E8_FEB8_6659_FD93)
}

/// The seed of the capture's noise.
pub fn noise_seed(seed: u64) -> u64 {
    seed ^ 0xA076_1D64_78BD_642F
}

/// The channel of a cell spec at capture rate `fs`.
pub fn cell_channel(
    c: &CellSpec,
    fs: f64,
    center_frequency: Option<f64>,
    carrier_phase: bool,
) -> StaticChannel {
    let delay_rate = match center_frequency {
        // A Doppler f_D comes from a closing speed v = f_D c / f_c; the delay changes at -v/c = -f_D/f_c.
        Some(fc) => -c.doppler / fc,
        None => 0.0,
    };
    StaticChannel {
        delay0_s: c.delay / fs,
        delay_rate,
        taps: c
            .taps
            .iter()
            .map(|t| {
                (
                    t.delay_ns * 1e-9,
                    Complex64::from_polar(10f64.powf(t.gain_db / 20.0), t.phase_deg.to_radians()),
                )
            })
            .collect(),
        carrier_hz: if carrier_phase {
            center_frequency
        } else {
            None
        },
    }
}

/// Port weights of a cell spec (default 1 for every port).
pub fn port_weights(c: &CellSpec) -> Vec<Complex32> {
    match &c.port_weights {
        Some(w) => w.iter().map(|&[re, im]| Complex32::new(re, im)).collect(),
        None => vec![Complex32::new(1.0, 0.0); usize::from(c.ports)],
    }
}

/// Mean |X_k|^2 over the occupied subcarriers and all symbols of one frame (from `sfn`), after the
/// cell's amplitude, port weights and its channel at t = 0: the numerator of the per-RE SNR.
pub fn re_power(
    source: &mut dyn GridSource,
    channel: &mut dyn Channel,
    amplitude: f32,
    weights: &[Complex32],
    sfn: u16,
    fs: f64,
) -> f64 {
    let num: Numerology = source.numerology().clone();
    let mut grids: Vec<ResourceGrid> = (0..source.ports())
        .map(|_| ResourceGrid::new(&num))
        .collect();
    let mut paths: Vec<Path> = Vec::new();
    channel.paths_at(0.0, &mut paths);
    let fi: Vec<i64> = (0..num.n_sc())
        .map(|k| num.subcarrier_freq_index(k))
        .collect();
    let mut h = vec![Complex32::default(); num.n_sc()];
    // The delay's whole-sample part does not change |H|; the residual is what shapes it.
    let terms: Vec<(f64, Complex64)> = paths.iter().map(|p| (p.delay_s * fs, p.gain)).collect();
    let fft = (fs / crate::lte::numerology::SUBCARRIER_SPACING_HZ).round() as usize;
    super::channel::add_frequency_response(&terms, &fi, fft.max(1), &mut h);
    let (mut sum, mut count) = (0.0f64, 0u64);
    for sf in 0..10u8 {
        source.subframe(sfn, sf, &mut grids);
        for l in 0..num.symbols_per_subframe() {
            for (k, hk) in h.iter().enumerate() {
                let x: Complex32 = grids
                    .iter()
                    .zip(weights)
                    .map(|(g, &w)| g.get(k, l) * w)
                    .sum();
                sum += f64::from((x * *hk * amplitude).norm_sqr());
                count += 1;
            }
        }
    }
    if count == 0 {
        0.0
    } else {
        sum / count as f64
    }
}

/// Builds the synthesiser and the truth of a capture named `name`.
pub fn build(
    cfg: &SynthConfig,
    name: &str,
    make_source: &mut SourceFactory<'_>,
) -> Result<BuiltSynth> {
    let geo = cfg.validate()?;
    let fs = geo.sample_rate;
    let mut cells = Vec::with_capacity(cfg.cells.len());
    let mut truth_cells = Vec::with_capacity(cfg.cells.len());
    let mut re_powers = Vec::with_capacity(cfg.cells.len());
    let mut mean_power = 0.0;
    for c in &cfg.cells {
        let seed = cell_seed(cfg.seed, c.pci);
        let amplitude = 10f64.powf(c.power_db / 20.0) as f32;
        let weights = port_weights(c);
        let mut pre_source = make_source(c, seed)?;
        let mut pre_channel = cell_channel(c, fs, cfg.center_frequency, cfg.carrier_phase);
        let p_re = re_power(
            pre_source.as_mut(),
            &mut pre_channel,
            amplitude,
            &weights,
            c.sfn,
            fs,
        );
        re_powers.push(p_re);
        let n_sc = pre_source.numerology().n_sc() as f64;
        mean_power += p_re * n_sc / geo.fft_size as f64;
        let channel = cell_channel(c, fs, cfg.center_frequency, cfg.carrier_phase);
        let mut ch_for_truth = channel.clone();
        let mut scratch = Vec::new();
        let frame_len = (geo.fft_size * 150) as f64;
        let (frame_start, sfn_at) =
            first_frame_start(frame_len, cfg.start_offset as f64, c.sfn, fs, &mut |t| {
                ch_for_truth.paths_at(t, &mut scratch);
                scratch.first().map_or(0.0, |p| p.delay_s * fs)
            });
        truth_cells.push(TruthCell {
            pci: c.pci,
            n_id_1: c.pci / 3,
            n_id_2: c.pci % 3,
            ports: c.ports,
            n_rb: c.n_rb,
            rel_power_db: c.power_db,
            delay_samples: c.delay,
            frame_start_sample: frame_start,
            sfn_at_frame_start: sfn_at,
            cfo_hz: Some(c.cfo),
            doppler_hz: Some(c.doppler),
            taps: c
                .taps
                .iter()
                .map(|t| TruthTap {
                    delay_ns: t.delay_ns,
                    gain_db: t.gain_db,
                    phase_deg: t.phase_deg,
                })
                .collect(),
        });
        cells.push(SynthCell {
            source: make_source(c, seed)?,
            channel: Box::new(channel),
            amplitude,
            port_weights: weights,
            rotation_hz: c.cfo + c.doppler,
            sfn: c.sfn,
        });
    }
    // The strongest cell by per-RE power sets the noise level and the headline CFO.
    let strongest =
        re_powers.iter().enumerate().fold(
            0usize,
            |best, (i, &p)| if p > re_powers[best] { i } else { best },
        );
    let noise_variance = cfg
        .snr_db
        .map(|snr| re_powers[strongest] / 10f64.powf(snr / 10.0));
    let noise = noise_variance.map(|v| Awgn::new(v, noise_seed(cfg.seed)));
    mean_power += noise_variance.unwrap_or(0.0);
    let synth = Synthesizer::new(
        fs,
        geo.fft_size,
        cfg.start_offset,
        geo.samples,
        cells,
        noise,
    )?;
    let truth = Truth {
        name: name.to_string(),
        sample_rate: fs,
        n_rb: cfg.cells.iter().map(|c| c.n_rb).max().unwrap_or(6),
        samples: geo.samples,
        duration_ms: geo.samples as f64 * 1e3 / fs,
        cfo_hz: cfg.cells[strongest].cfo,
        snr_re_db: cfg.snr_db,
        snr_definition: SNR_DEFINITION.to_string(),
        frame_start_note: FRAME_START_NOTE.to_string(),
        cells: truth_cells,
    };
    Ok(BuiltSynth {
        synth,
        truth,
        noise_variance,
        mean_sample_power: mean_power,
        re_power: re_powers,
    })
}
