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
/// Length of the PSS template: one OFDM symbol body at 1.92 Msps.
pub const TEMPLATE_LEN: usize = 128;
/// Overlap-save FFT size; each block yields BLOCK - TEMPLATE_LEN + 1 valid lags, of which we use STEP.
const BLOCK: usize = 256;
const STEP: usize = 128;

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
        let mut acc = vec![0.0f32; n_hyp * HALF_FRAME];
        let n_lags = (y.len() + 1).saturating_sub(TEMPLATE_LEN);
        let mut count = vec![0u32; HALF_FRAME];
        for (lag, c) in count.iter_mut().enumerate().take(n_lags.min(HALF_FRAME)) {
            *c = ((n_lags - 1 - lag) / HALF_FRAME + 1) as u32;
        }
        let mut blk = vec![Complex32::default(); BLOCK];
        let mut prod = vec![Complex32::default(); BLOCK];
        let mut scratch = vec![
            Complex32::default();
            self.fft
                .get_inplace_scratch_len()
                .max(self.ifft.get_inplace_scratch_len())
        ];
        let mut start = 0;
        while start < n_lags {
            blk.fill(Complex32::default());
            let end = (start + BLOCK).min(y.len());
            blk[..end - start].copy_from_slice(&y[start..end]);
            self.fft.process_with_scratch(&mut blk, &mut scratch);
            let valid = STEP.min(n_lags - start);
            for (h, filt) in self.filters.iter().enumerate() {
                for ((p, a), b) in prod.iter_mut().zip(&blk).zip(filt) {
                    *p = a * b;
                }
                self.ifft.process_with_scratch(&mut prod, &mut scratch);
                let row = &mut acc[h * HALF_FRAME..(h + 1) * HALF_FRAME];
                let mut bin = start % HALF_FRAME;
                for c in &prod[..valid] {
                    row[bin] += c.norm_sqr();
                    bin += 1;
                    if bin == HALF_FRAME {
                        bin = 0;
                    }
                }
            }
            start += STEP;
        }
        // Noise-only E|c|^2 = sigma^2 * E_t * BLOCK^2 (unnormalised FFT pair).
        let sigma2 = y.iter().map(|v| v.norm_sqr()).sum::<f32>() / y.len().max(1) as f32;
        let norm = (sigma2 * self.template_energy).max(f32::MIN_POSITIVE) * (BLOCK * BLOCK) as f32;
        let mut stat: [Vec<f32>; 3] = std::array::from_fn(|_| vec![0.0; HALF_FRAME]);
        let mut cfo_index: [Vec<u16>; 3] = std::array::from_fn(|_| vec![0; HALF_FRAME]);
        for root in 0..3 {
            for lag in 0..HALF_FRAME {
                if count[lag] == 0 {
                    continue;
                }
                let mut best = 0.0f32;
                let mut bi = 0usize;
                for i in 0..n_cfo {
                    let v = acc[(root * n_cfo + i) * HALF_FRAME + lag];
                    if v > best {
                        best = v;
                        bi = i;
                    }
                }
                stat[root][lag] = best / (norm * count[lag] as f32);
                cfo_index[root][lag] = bi as u16;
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
