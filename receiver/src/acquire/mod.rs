//! Blind LTE cell acquisition: every FDD cell in a capture with its identity, frame timing, carrier
//! offset and MIB, integrating over the whole capture so that weak cells are found.
//!
//! Stages (all at 1.92 Msps, the central 6 RB): resample -> PSS search over roots and carrier offsets
//! with half-frame accumulation -> per peak, SSS decision (N_ID_1, subframe parity, CP) -> CRS
//! refinement of carrier offset and timing -> PBCH/MIB, soft-combined over frames.

pub mod delay;
pub mod demod;
pub mod mib;
pub mod pss_search;
pub mod refine;
pub mod sync;
pub mod threshold;

use crate::dsp::resample::resample_fft;
use crate::dsp::rotate::rotate_in_place;
use crate::lte::numerology::CyclicPrefix;
use crate::lte::{PhichDuration, PhichResource};
use crate::{Complex32, Error, Result};
use pss_search::{PssSearchConfig, PssSearcher, HALF_FRAME, SEARCH_RATE_HZ};
use serde::{Deserialize, Serialize};

/// Lowest capture rate accepted: the central 6 RB need 1.92 Msps (TS 36.211 table 6.12-1, N = 128).
pub const MIN_SAMPLE_RATE_HZ: f64 = 1.92e6;
/// The PSS lags within this many samples (1.92 Msps) of a found peak of the same root belong to it
/// (main lobe and the first sidelobes of the ZC autocorrelation, plus a little delay spread).
const PEAK_EXCLUSION: usize = 4;
/// An SSS decision counts only if its metric beats the best other N_ID_1 by this ratio; under noise
/// the best of 336 hypotheses beats the runner-up by < 1.3 in 99% of trials (measured, 40 ms captures).
const SSS_MIN_RATIO: f64 = 1.3;

/// All cells in one capture are seen through the same receiver oscillator, so their carrier offsets
/// agree to within the eNodeB frequency error (+-0.05 ppm, TS 36.104 6.5.1: +-100 Hz at 2 GHz, twice
/// for two cells) plus Doppler (+-200 Hz for a 30 m/s UAV at 2 GHz). The ZC sequences' delay-Doppler
/// ambiguity makes ghost PSS peaks at offsets >= 7.5 kHz from a real one; 2 kHz separates the two.
pub const CFO_COMMON_TOL_HZ: f64 = 2_000.0;
/// A frame estimated to start up to this many capture samples before index 0 is taken to start at 0:
/// within the timing estimate's uncertainty, and reporting the next frame instead would be a whole
/// frame wrong.
pub const FRAME_START_TOLERANCE: f64 = 0.5;

/// The (root, offset, lag) cells of the PSS search are not independent (neighbouring offsets and lags
/// overlap): the noise-only maxima behave like those of about a fifth as many independent cells.
/// Measured over 150 noise-only captures each of 40 ms (K = 7 half-frames: median 3.66, 99th
/// percentile 4.26) and 20 ms (K = 3: 5.48, 6.74); with this fraction the threshold at a 1% false-alarm
/// rate is 4.47 (K = 7) and 8.3 (K = 3), both above the measured 99th percentiles.
pub const EFFECTIVE_CELL_FRACTION: f64 = 0.2;

/// Settings of the acquisition.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AcquireConfig {
    /// Carrier offsets searched: +- this, Hz.
    pub cfo_max_hz: f64,
    /// Carrier-offset grid step of the PSS search, Hz.
    pub cfo_step_hz: f64,
    /// Probability of a false PSS detection over the whole search of one noise-only capture.
    pub false_alarm: f64,
    /// At most this many cells are reported.
    pub max_cells: usize,
    /// Only the first this many milliseconds of the capture are searched (memory and time bound).
    pub max_window_ms: f64,
}

impl Default for AcquireConfig {
    fn default() -> Self {
        let pss = PssSearchConfig::default();
        AcquireConfig {
            cfo_max_hz: pss.cfo_max_hz,
            cfo_step_hz: pss.cfo_step_hz,
            // The target: <= 1% false alarms on noise-only captures.
            false_alarm: 1e-2,
            max_cells: 8,
            max_window_ms: 200.0,
        }
    }
}

/// The MIB as reported in `acquire --json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MibReport {
    pub crc_ok: bool,
    pub n_rb: u16,
    pub ports: u8,
    pub phich_duration: PhichDuration,
    pub phich_resource: PhichResource,
    /// SFN of the frame that starts at `frame_start_sample`.
    pub sfn: u16,
}

/// One cell found, as reported in `acquire --json` (SPEC section 6).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CellReport {
    pub pci: u16,
    pub n_id_1: u16,
    pub n_id_2: u8,
    /// First sample of subframe 0 of the earliest frame that starts at index >= 0, at the capture's
    /// rate (fractional).
    pub frame_start_sample: f64,
    /// SFN of that frame (null without a MIB).
    pub sfn: Option<u16>,
    pub cfo_hz: f64,
    /// PSS peak over the noise floor of the normalised, accumulated correlation (linear).
    pub psr: f64,
    /// Per-RE SNR estimated on the PSS, dB.
    pub snr_db: f64,
    pub cp: CyclicPrefix,
    pub duplex: String,
    pub mib: Option<MibReport>,
}

/// Finds the cells in `x`, sampled at `fs`.
pub fn acquire(x: &[Complex32], fs: f64, cfg: &AcquireConfig) -> Result<Vec<CellReport>> {
    if !(fs.is_finite() && fs >= MIN_SAMPLE_RATE_HZ - 1e-6) {
        return Err(Error::invalid(
            "sample rate",
            format!("{fs} Hz is below the 1.92 Msps that LTE acquisition needs"),
        ));
    }
    let max_in = (cfg.max_window_ms * 1e-3 * fs) as usize;
    let x = &x[..x.len().min(max_in.max(1))];
    let ratio = fs / SEARCH_RATE_HZ;
    let mut y = if (ratio - 1.0).abs() < 1e-12 {
        x.to_vec()
    } else {
        resample_fft(x, fs, SEARCH_RATE_HZ)?
    };
    if y.len() < HALF_FRAME {
        return Err(Error::invalid(
            "capture",
            format!(
                "{} samples ({:.2} ms) is shorter than one half-frame (5 ms)",
                x.len(),
                x.len() as f64 / fs * 1e3
            ),
        ));
    }
    // Remove a DC offset (cheap receivers have one); LTE leaves the DC subcarrier empty.
    let mean = y.iter().sum::<Complex32>() / y.len() as f32;
    for v in &mut y {
        *v -= mean;
    }
    let searcher = PssSearcher::new(&PssSearchConfig {
        cfo_max_hz: cfg.cfo_max_hz,
        cfo_step_hz: cfg.cfo_step_hz,
    })?;
    let surface = searcher.search(&y);
    let cells_searched = (3 * surface.cfos.len() * HALF_FRAME) as f64 * EFFECTIVE_CELL_FRACTION;
    let theta =
        threshold::normalised_threshold(surface.half_frames, cfg.false_alarm / cells_searched);
    tracing::debug!(
        theta,
        half_frames = surface.half_frames,
        max = ?surface.stat.iter().map(|r| r.iter().copied().fold(0.0f32, f32::max)).collect::<Vec<_>>(),
        "pss surface"
    );
    let mut taken: [Vec<usize>; 3] = Default::default();
    let mut cells: Vec<CellReport> = Vec::new();
    // Each peak is examined at most once; a few more than max_cells allow for rejected candidates.
    for _ in 0..(4 * cfg.max_cells) {
        let mut best: Option<(usize, usize, f32)> = None;
        for (root, (stat, taken)) in surface.stat.iter().zip(&taken).enumerate() {
            for (lag, &s) in stat.iter().enumerate() {
                let near = taken.iter().any(|&t| {
                    let d = lag.abs_diff(t);
                    d.min(HALF_FRAME - d) <= PEAK_EXCLUSION
                });
                if !near && best.is_none_or(|b| s > b.2) {
                    best = Some((root, lag, s));
                }
            }
        }
        let Some((root, lag, s)) = best else { break };
        if f64::from(s) < theta || cells.len() >= cfg.max_cells {
            break;
        }
        taken[root].push(lag);
        let coarse = surface.cfos[usize::from(surface.cfo_index[root][lag])];
        let tol = FRAME_START_TOLERANCE / ratio;
        let Some(cell) = examine(&y, root as u8, lag, coarse, &surface.stat[root], s, tol) else {
            continue;
        };
        // The strongest confirmed cell fixes the receiver's carrier offset for all others.
        if let Some(first) = cells.first() {
            if (cell.cfo_hz - first.cfo_hz).abs() > CFO_COMMON_TOL_HZ {
                tracing::debug!(
                    pci = cell.pci,
                    cfo = cell.cfo_hz,
                    "rejected: carrier offset unlike the strongest cell's"
                );
                continue;
            }
        }
        match cells.iter_mut().find(|c| c.pci == cell.pci) {
            // The same cell again (a multipath echo, or a neighbouring offset): keep the stronger.
            Some(c) if c.psr >= cell.psr => {}
            Some(c) => *c = cell,
            None => cells.push(cell),
        }
    }
    for c in &mut cells {
        c.frame_start_sample *= ratio;
    }
    cells.sort_by(|a, b| b.psr.total_cmp(&a.psr));
    Ok(cells)
}

/// From one PSS peak to a cell report, or None if the SSS does not confirm it.
fn examine(
    y: &[Complex32],
    n_id_2: u8,
    lag: usize,
    coarse_cfo: f64,
    stat: &[f32],
    peak: f32,
    start_tol: f64,
) -> Option<CellReport> {
    let mut yc = y.to_vec();
    rotate_in_place(&mut yc, -coarse_cfo, SEARCH_RATE_HZ, 0.0);
    let sync = sync::detect_sss(&yc, n_id_2, lag)?;
    tracing::debug!(
        n_id_2,
        lag,
        coarse_cfo,
        n_id_1 = sync.n_id_1,
        ratio = sync.sss_ratio,
        snr_db = sync.snr_db,
        cp = ?sync.cp,
        "sss"
    );
    if sync.sss_ratio < SSS_MIN_RATIO {
        return None;
    }
    let pci = 3 * sync.n_id_1 + u16::from(sync.n_id_2);
    let mut cfo = coarse_cfo + sync.cfo_residual_hz;
    let mut yf = y.to_vec();
    rotate_in_place(&mut yf, -cfo, SEARCH_RATE_HZ, 0.0);
    let r = refine::refine(&yf, pci, sync.cp, sync.frame_start);
    tracing::debug!(
        pci,
        sss_frame_start = sync.frame_start,
        dtau = r.dtau,
        dcfo = r.dcfo_hz,
        cfo_sigma = r.cfo_sigma_hz,
        "refined"
    );
    cfo += r.dcfo_hz;
    let frame_len = (2 * HALF_FRAME) as f64;
    let mut frame_start = (sync.frame_start + r.dtau).rem_euclid(frame_len);
    if frame_start > frame_len - start_tol {
        frame_start -= frame_len;
    }
    let mut yf = y.to_vec();
    rotate_in_place(&mut yf, -cfo, SEARCH_RATE_HZ, 0.0);
    let mib = mib::decode_mib(&yf, pci, sync.cp, frame_start);
    let mut sorted: Vec<f32> = stat.to_vec();
    sorted.sort_by(f32::total_cmp);
    let floor = f64::from(sorted[sorted.len() / 2]).max(1e-12);
    Some(CellReport {
        pci,
        n_id_1: sync.n_id_1,
        n_id_2: sync.n_id_2,
        frame_start_sample: frame_start,
        sfn: mib.map(|m| m.sfn_first),
        cfo_hz: cfo,
        psr: f64::from(peak) / floor,
        snr_db: sync.snr_db,
        cp: sync.cp,
        duplex: "fdd".to_string(),
        mib: mib.map(|m| MibReport {
            crc_ok: true,
            n_rb: m.mib.n_rb,
            ports: m.ports,
            phich_duration: m.mib.phich_duration,
            phich_resource: m.mib.phich_resource,
            sfn: m.sfn_first,
        }),
    })
}
