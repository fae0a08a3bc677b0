//! PSS search at 1.92 Msps: matched filtering of the three PSS roots over a grid of carrier offsets,
//! |correlation|^2 accumulated non-coherently over half-frames (the PSS repeats every 5 ms).

use crate::lte::numerology::{CyclicPrefix, Numerology};
use crate::lte::ofdm::OfdmModulator;
use crate::lte::pss::{pss_sequence, pss_symbol_in_slot, sync_subcarrier, SYNC_LEN};
use crate::lte::ResourceGrid;
use crate::{Complex32, Error, Result};
use rustfft::{Fft, FftPlanner};
use std::sync::Arc;

/// Samples per half-frame (5 ms) at 1.92 Msps: the PSS period.
pub const HALF_FRAME: usize = 9_600;
/// Sample rate of the search, Hz: the central 6 RB (72 subcarriers) that carry PSS, SSS and PBCH.
pub const SEARCH_RATE_HZ: f64 = 1.92e6;
/// Half the PSS bandwidth, Hz: 31 subcarriers of 15 kHz each side of DC (TS 36.211 6.11.1.2).
const PSS_HALF_WIDTH_HZ: f64 = 31.0 * 15e3;
/// Length of the PSS template: one OFDM symbol body at 1.92 Msps.
pub const TEMPLATE_LEN: usize = 128;
/// Overlap-save FFT size; each block yields BLOCK - TEMPLATE_LEN + 1 valid lags, of which we use STEP.
/// STEP divides the half-frame, so a range of STEP lags is accumulated over every half-frame while
/// its sums (3 x 41 hypotheses x STEP floats, 400 kB) stay in cache; 1024 was the fastest size
/// measured (256: 51 ms, 512: 43, 1024: 40, 2048: 41 ms per 40 ms capture, whole acquisition).
const BLOCK: usize = 1024;
const STEP: usize = 800;
const _: () = assert!(HALF_FRAME.is_multiple_of(STEP) && STEP + TEMPLATE_LEN <= BLOCK + 1);

/// Settings of the PSS search.
#[derive(Debug, Clone, PartialEq)]
pub struct PssSearchConfig {
    /// The carrier offsets searched are -cfo_max_hz ..= +cfo_max_hz, Hz.
    pub cfo_max_hz: f64,
    /// Spacing of the carrier-offset grid, Hz. A PSS symbol lasts 66.7 us, so an offset error of
    /// step/2 costs |sinc(step/2 * 66.7 us)|^2: 0.4 dB at the default 5 kHz.
    pub cfo_step_hz: f64,
}

impl Default for PssSearchConfig {
    fn default() -> Self {
        PssSearchConfig {
            // SPEC section 3: cheap receivers are tens of ppm off; search at least +-100 kHz.
            cfo_max_hz: 100e3,
            cfo_step_hz: 5e3,
        }
    }
}

/// The accumulated search statistic, normalised so that its noise-only mean is 1 in every cell.
#[derive(Debug, Clone)]
pub struct PssSurface {
    /// Carrier offsets of the grid, Hz.
    pub cfos: Vec<f64>,
    /// stat[root][lag]: the best over carrier offsets, lag = body start of the PSS modulo HALF_FRAME.
    pub stat: [Vec<f32>; 3],
    /// The carrier-offset index that gave stat[root][lag].
    pub cfo_index: [Vec<u16>; 3],
    /// Half-frames accumulated (the smallest count over lags).
    pub half_frames: u32,
}

/// The PSS time-domain template of root `n_id_2` at 1.92 Msps, normal CP (the body does not depend on
/// the CP; the PSS symbol index differs but its content does not).
pub fn pss_template(n_id_2: u8) -> Vec<Complex32> {
    let num = Numerology::central_6rb(CyclicPrefix::Normal);
    let mut grid = ResourceGrid::new(&num);
    let d = pss_sequence(n_id_2);
    let l = pss_symbol_in_slot(CyclicPrefix::Normal);
    for (n, &v) in d.iter().enumerate().take(SYNC_LEN) {
        grid.set(sync_subcarrier(&num, n), l, v);
    }
    let mut m = OfdmModulator::new(&num);
    let cp = num.cp_len(l);
    let mut out = vec![Complex32::default(); cp + num.fft_size];
    m.modulate_symbol(l, grid.symbol(l), &mut out);
    out[cp..].to_vec()
}

/// Matched-filter bank of the three PSS roots over the carrier-offset grid.
pub struct PssSearcher {
    cfos: Vec<f64>,
    /// conj(FFT_BLOCK(template rotated by cfo)), [root * n_cfo + i].
    filters: Vec<Vec<Complex32>>,
    template_energy: f32,
    fft: Arc<dyn Fft<f32>>,
    ifft: Arc<dyn Fft<f32>>,
}

impl std::fmt::Debug for PssSearcher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PssSearcher")
            .field("cfos", &self.cfos.len())
            .finish()
    }
}

impl PssSearcher {
    pub fn new(cfg: &PssSearchConfig) -> Result<Self> {
        if !(cfg.cfo_max_hz.is_finite() && cfg.cfo_max_hz >= 0.0 && cfg.cfo_max_hz <= 480e3) {
            return Err(Error::invalid(
                "cfo_max_hz",
                format!(
                    "{} Hz: must be within 0 ..= 480 kHz (half the search bandwidth)",
                    cfg.cfo_max_hz
                ),
            ));
        }
        if !(cfg.cfo_step_hz.is_finite() && cfg.cfo_step_hz >= 100.0) {
            return Err(Error::invalid(
                "cfo_step_hz",
                format!("{} Hz: must be >= 100 Hz", cfg.cfo_step_hz),
            ));
        }
        let n_side = (cfg.cfo_max_hz / cfg.cfo_step_hz).ceil() as i64;
        let cfos: Vec<f64> = (-n_side..=n_side)
            .map(|i| i as f64 * cfg.cfo_step_hz)
            .collect();
        let mut planner = FftPlanner::new();
        let fft = planner.plan_fft_forward(BLOCK);
        let ifft = planner.plan_fft_inverse(BLOCK);
        let mut filters = Vec::with_capacity(3 * cfos.len());
        let mut template_energy = 0.0;
        for root in 0..3u8 {
            let t = pss_template(root);
            template_energy = t.iter().map(|v| v.norm_sqr()).sum();
            for &f in &cfos {
                let mut buf = vec![Complex32::default(); BLOCK];
                for (m, &v) in t.iter().enumerate() {
                    let ph = 2.0 * std::f64::consts::PI * f * m as f64 / SEARCH_RATE_HZ;
                    buf[m] = v * Complex32::from_polar(1.0, ph as f32);
                }
                fft.process(&mut buf);
                for v in &mut buf {
                    *v = v.conj();
                }
                filters.push(buf);
            }
        }
        Ok(PssSearcher {
            cfos,
            filters,
            template_energy,
            fft,
            ifft,
        })
    }

    /// The carrier-offset grid, Hz.
    pub fn cfos(&self) -> &[f64] {
        &self.cfos
    }

    /// Correlates `y` (1.92 Msps) with every root and offset and accumulates over half-frames.
    pub fn search(&self, y: &[Complex32]) -> PssSurface {
        let n_cfo = self.cfos.len();
        let n_hyp = 3 * n_cfo;
        let n_lags = (y.len() + 1).saturating_sub(TEMPLATE_LEN);
        let mut count = vec![0u32; HALF_FRAME];
        for (lag, c) in count.iter_mut().enumerate().take(n_lags.min(HALF_FRAME)) {
            *c = ((n_lags - 1 - lag) / HALF_FRAME + 1) as u32;
        }
        // The noise floor is measured where the filters look: the PSS band widened by the largest
        // offset searched. A decimator's transition band (the half-band cascade's response falls
        // to -6 dB at 960 kHz) must not lower the estimate and so the threshold's false-alarm rate.
        let band_hz = PSS_HALF_WIDTH_HZ + self.cfos.iter().fold(0.0f64, |m, f| m.max(f.abs()));
        let in_band: Vec<usize> = (0..BLOCK)
            .filter(|&k| {
                let k = if k > BLOCK / 2 {
                    k as f64 - BLOCK as f64
                } else {
                    k as f64
                };
                (k * SEARCH_RATE_HZ / BLOCK as f64).abs() <= band_hz
            })
            .collect();
        let mut band_energy = 0.0f64;
        let mut full_blocks = 0usize;
        let mut stat: [Vec<f32>; 3] = std::array::from_fn(|_| vec![0.0; HALF_FRAME]);
        let mut cfo_index: [Vec<u16>; 3] = std::array::from_fn(|_| vec![0; HALF_FRAME]);
        let mut acc = vec![0.0f32; n_hyp * STEP];
        let mut blk = vec![Complex32::default(); BLOCK];
        let mut prod = vec![Complex32::default(); BLOCK];
        let mut scratch = vec![
            Complex32::default();
            self.fft
                .get_inplace_scratch_len()
                .max(self.ifft.get_inplace_scratch_len())
        ];
        for lag0 in (0..HALF_FRAME.min(n_lags)).step_by(STEP) {
            acc.fill(0.0);
            let mut start = lag0;
            while start < n_lags {
                blk.fill(Complex32::default());
                let end = (start + BLOCK).min(y.len());
                blk[..end - start].copy_from_slice(&y[start..end]);
                self.fft.process_with_scratch(&mut blk, &mut scratch);
                if end - start == BLOCK {
                    band_energy += in_band
                        .iter()
                        .map(|&k| f64::from(blk[k].norm_sqr()))
                        .sum::<f64>();
                    full_blocks += 1;
                }
                let valid = STEP.min(n_lags - start);
                for (filt, row) in self.filters.iter().zip(acc.chunks_exact_mut(STEP)) {
                    for ((p, a), b) in prod.iter_mut().zip(&blk).zip(filt) {
                        *p = a * b;
                    }
                    self.ifft.process_with_scratch(&mut prod, &mut scratch);
                    for (r, c) in row[..valid].iter_mut().zip(&prod[..valid]) {
                        *r += c.norm_sqr();
                    }
                }
                start += HALF_FRAME;
            }
            // The best carrier offset per root and lag of this range.
            for root in 0..3 {
                for i in 0..STEP.min(HALF_FRAME - lag0) {
                    let lag = lag0 + i;
                    if count[lag] == 0 {
                        continue;
                    }
                    let mut best = 0.0f32;
                    let mut bi = 0usize;
                    for k in 0..n_cfo {
                        let v = acc[(root * n_cfo + k) * STEP + i];
                        if v > best {
                            best = v;
                            bi = k;
                        }
                    }
                    stat[root][lag] = best / count[lag] as f32;
                    cfo_index[root][lag] = bi as u16;
                }
            }
        }
        // Noise-only E|Y_k|^2 = sigma^2 * BLOCK per bin, and E|c|^2 = sigma^2 * E_t * BLOCK^2 (an
        // unnormalised FFT pair); a capture shorter than a block falls back to its mean power.
        let sigma2 = if full_blocks > 0 && !in_band.is_empty() {
            (band_energy / (full_blocks * in_band.len() * BLOCK) as f64) as f32
        } else {
            y.iter().map(|v| v.norm_sqr()).sum::<f32>() / y.len().max(1) as f32
        };
        let norm = (sigma2 * self.template_energy).max(f32::MIN_POSITIVE) * (BLOCK * BLOCK) as f32;
        for row in &mut stat {
            for v in row.iter_mut() {
                *v /= norm;
            }
        }
        let half_frames = count.iter().copied().filter(|&c| c > 0).min().unwrap_or(0);
        PssSurface {
            cfos: self.cfos.clone(),
            stat,
            cfo_index,
            half_frames,
        }
    }
}
