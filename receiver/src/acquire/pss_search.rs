//! PSS search at 1.92 Msps: matched filtering of the three PSS roots over a grid of carrier offsets,
//! |correlation|^2 accumulated non-coherently over half-frames (the PSS repeats every 5 ms).
//!
//! Wide offset ranges are searched in two stages. The coarse stage runs the overlap-save filter bank
//! only for the offsets within +-COARSE_SPAN_HZ; an offset farther out still shows there, because a
//! Zadoff-Chu sequence shifted in frequency resembles itself shifted in time (its delay-Doppler
//! ridge), at a lag and with a loss that depend on the root and the offset difference (measured on
//! our own templates at construction, `Image`). The strongest coarse lags of each root are then
//! rescored with the exact template of every offset whose image they may be, at the lag that image
//! implies, and only those exact values form the surface: the threshold applies to full-coherence
//! correlations of the whole grid, as in a full search.

use super::kernels;
use crate::lte::numerology::{CyclicPrefix, Numerology};
use crate::lte::ofdm::OfdmModulator;
use crate::lte::pss::{pss_sequence, pss_symbol_in_slot, sync_subcarrier, SYNC_LEN};
use crate::lte::ResourceGrid;
use crate::{Complex32, Error, Result};
use rustfft::{Fft, FftPlanner};
use std::sync::{Arc, Mutex, OnceLock};

/// Samples per half-frame (5 ms) at 1.92 Msps: the PSS period.
pub const HALF_FRAME: usize = 9_600;
/// Sample rate of the search, Hz: the central 6 RB (72 subcarriers) that carry PSS, SSS and PBCH.
pub const SEARCH_RATE_HZ: f64 = 1.92e6;
/// Half the PSS bandwidth, Hz: 31 subcarriers of 15 kHz each side of DC (TS 36.211 6.11.1.2).
const PSS_HALF_WIDTH_HZ: f64 = 31.0 * 15e3;
/// Length of the PSS template: one OFDM symbol body at 1.92 Msps.
pub const TEMPLATE_LEN: usize = kernels::DOT_LEN;
/// Overlap-save FFT size; each block yields STEP = BLOCK - TEMPLATE_LEN + 1 valid lags (STEP_EVEN of
/// them at even lags). A range of that many lags is accumulated over every half-frame while its sums
/// (hypotheses x outputs floats) stay in cache (the last range of a half-frame is shorter); 1024 was
/// the fastest size measured (256: 51 ms, 512: 43, 1024: 40, 2048: 41 ms per 40 ms capture, whole
/// acquisition, full 123-filter search).
const BLOCK: usize = 1024;
/// A search at even lags only (`Lags::Even`) takes the even outputs of the BLOCK-point inverse
/// transform, which a HALF_BLOCK-point inverse transform of the product folded onto its first half
/// (bins k and k + HALF_BLOCK added) gives exactly, at 0.45x the cost. A peak can then lie a whole
/// sample from the nearest even lag, where the PSS correlation keeps |sinc(930 kHz * 0.52 us)|^2 =
/// 0.43 of its power (3.6 dB; 0.82 half a sample off, the worst case of a search at every lag):
/// fine for ranking lags that are then computed exactly when the cells sought are strong (the early
/// search, the screening after cancellation), not for the weak-signal search, which stays at every
/// lag (measured: P(PCI+time) at -12 dB per RE 0.74 -> 0.63, 200 ms at -18 dB 0.61 -> 0.49 with it).
const HALF_BLOCK: usize = BLOCK / 2;
/// Valid lags per block, all used by a search at every lag (`Lags::All`).
const STEP: usize = BLOCK - TEMPLATE_LEN + 1;
/// Lags per range and block of a search at even lags (`Lags::Even`): STEP rounded down to even, so
/// that every range and every block starts at an even lag (HALF_FRAME is even).
const STEP_EVEN: usize = STEP & !1;

/// The lags the overlap-save stage computes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Lags {
    /// Every lag (BLOCK-point inverse transforms): the surface of a single-offset search whose
    /// peaks time the cells directly.
    All,
    /// The even lags (HALF_BLOCK), then the neighbours of the strongest exactly: a search whose
    /// peaks are rescored (`PssSearcher::rescore`) or only screened for new cells
    /// (`PssSearcher::fill_odd_lags`).
    Even,
}

impl Lags {
    /// Lags apart of two outputs of one block.
    fn stride(self) -> usize {
        match self {
            Lags::All => 1,
            Lags::Even => 2,
        }
    }

    /// Lags per range and block.
    fn step(self) -> usize {
        match self {
            Lags::All => STEP,
            Lags::Even => STEP_EVEN,
        }
    }
}

/// Carrier offsets the coarse stage searches exactly, +- Hz: one and a half subcarriers (15 kHz, TS
/// 36.211 6.12) each side. Within it the two-stage search equals the full one, so the sensitivity
/// benchmark's +-20 kHz loses nothing; beyond it the coarse stage sees an offset through its
/// Zadoff-Chu image, whose worst loss over the three roots and +-100 kHz is 3.4 dB (amplitude 0.68,
/// `images_cover_the_grid`) instead of the 5.7 dB of a coarse stage of the central subcarrier only.
const COARSE_SPAN_HZ: f64 = 22.5e3;
/// Coarse lags per root rescored exactly. Every cell makes one coarse peak per coarse offset (its
/// images), a few apart; 16 leave room for the images of two or three cells and the noise peaks that
/// may outrank a weak cell's best image.
const RESCORE_PER_ROOT: usize = 16;
/// Half-frames combined coherently at most (`PssSearcher::coherent`): 200 ms, over which the
/// phase of a cell seen from a UAV turns steadily (a Doppler that changes by a few Hz over it
/// costs a fraction of a bin).
pub const COHERENT_HALF_FRAMES: usize = 40;
/// Zero-padding of the coherent stage's transform: bins a quarter of their width apart lose at most
/// 0.2 dB to a carrier offset between two of them.
const COHERENT_OVERSAMPLING: usize = 4;
/// Coarse lags within this many samples of a stronger one of the same root are its main lobe.
const RESCORE_EXCLUSION: usize = 2;
/// A coarse offset h rescores an exact offset g only if h's image of g has at least this fraction of
/// the amplitude of g's best image: the others cannot hold g's strongest coarse response.
const IMAGE_MARGIN: f32 = 0.9;
/// Lags each side of the image-implied one that are rescored: the image lag is the argmax of a
/// noiseless correlation; noise moves a weak coarse peak by a sample. From the even lags of a
/// `Lags::Even` coarse stage the image lag is known to within a sample, and one lag more is
/// rescored on the side of the stronger even neighbour (`rescore_side`).
const RESCORE_LAG_SPREAD: i64 = 1;

/// Settings of the PSS search.
#[derive(Debug, Clone, PartialEq)]
pub struct PssSearchConfig {
    /// The carrier offsets searched are -cfo_max_hz ..= +cfo_max_hz, Hz.
    pub cfo_max_hz: f64,
    /// Spacing of the carrier-offset grid, Hz. A PSS symbol lasts 66.7 us, so an offset error of
    /// step/2 costs |sinc(step/2 * 66.7 us)|^2: 0.4 dB at the default 5 kHz.
    pub cfo_step_hz: f64,
}

impl PssSearchConfig {
    /// One carrier offset only, the signal's own centre: the search once a common offset is known
    /// and removed (the step is then unused; any valid one serves).
    pub fn single_offset() -> Self {
        PssSearchConfig {
            cfo_max_hz: 0.0,
            cfo_step_hz: 2_000.0,
        }
    }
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
    /// After a two-stage search only the rescored lags are non-zero.
    pub stat: [Vec<f32>; 3],
    /// The carrier-offset index that gave stat[root][lag].
    pub cfo_index: [Vec<u16>; 3],
    /// Half-frames accumulated (the smallest count over lags).
    pub half_frames: u32,
    /// Median of the statistic per root over all lags (the noise floor for the PSR).
    pub floor: [f64; 3],
    /// The noise-only E|c|^2 of one half-frame's correlation (sigma^2 times the template's energy),
    /// the statistic's unit.
    pub noise: f32,
}

/// A lag of the surface rescored coherently over half-frames (`PssSearcher::coherent`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoherentPeak {
    pub root: usize,
    pub lag: usize,
    /// The statistic: see `PssSearcher::coherent` (Gamma(2, 1) under noise in each Doppler bin).
    pub stat: f64,
    /// Doppler bins searched (the zero-padded transform's size).
    pub bins: usize,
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

/// How a PSS received with a carrier offset `delta` off a template's shows in that template's
/// correlation: its strongest lag relative to the true one, and the amplitude there relative to a
/// perfect match.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Image {
    pub shift: i64,
    pub amplitude: f32,
}

/// The images of root `n_id_2` for offset differences of `deltas_hz`: one PSS symbol with its
/// normal CP (data around it is uncorrelated, so zeros) against the unturned template, at every
/// lag at which the two overlap (one FFT correlation per difference).
pub fn pss_images(n_id_2: u8, deltas_hz: &[f64]) -> Vec<Image> {
    const N: usize = 512;
    let t = pss_template(n_id_2);
    let num = Numerology::central_6rb(CyclicPrefix::Normal);
    let cp = num.cp_len(pss_symbol_in_slot(CyclicPrefix::Normal));
    let n = t.len();
    let energy: f32 = t.iter().map(|v| v.norm_sqr()).sum();
    let mut planner = FftPlanner::new();
    let fft = planner.plan_fft_forward(N);
    let ifft = planner.plan_fft_inverse(N);
    let mut tf = vec![Complex32::default(); N];
    tf[..n].copy_from_slice(&t);
    fft.process(&mut tf);
    deltas_hz
        .iter()
        .map(|&delta| {
            // CP + body turned continuously from the CP's first sample, zeros after: a circular
            // correlation of length N >= 2 n + cp is the linear one.
            let mut rx = vec![Complex32::default(); N];
            for (i, r) in rx.iter_mut().enumerate().take(cp + n) {
                *r = t[(i + n - cp) % n] * turn(delta, i);
            }
            fft.process(&mut rx);
            for (r, b) in rx.iter_mut().zip(&tf) {
                *r *= b.conj();
            }
            ifft.process(&mut rx);
            let mut best = Image {
                shift: 0,
                amplitude: 0.0,
            };
            for (l, c) in rx.iter().enumerate() {
                let a = c.norm() / (N as f32 * energy);
                if a > best.amplitude {
                    let lag = if l < N / 2 {
                        l as i64
                    } else {
                        l as i64 - N as i64
                    };
                    best = Image {
                        shift: lag - cp as i64,
                        amplitude: a,
                    };
                }
            }
            best
        })
        .collect()
}

/// Images for offset differences of i * step, i = -span..=span, per root; built once per step and
/// span in a process (their correlations cost more than a search).
fn image_table(step_hz: f64, span: usize) -> Arc<[Vec<Image>; 3]> {
    type Cache = Mutex<Vec<((u64, usize), Arc<[Vec<Image>; 3]>)>>;
    static CACHE: OnceLock<Cache> = OnceLock::new();
    let key = (step_hz.to_bits(), span);
    let cache = CACHE.get_or_init(|| Mutex::new(Vec::new()));
    if let Ok(c) = cache.lock() {
        if let Some((_, t)) = c.iter().find(|(k, _)| *k == key) {
            return Arc::clone(t);
        }
    }
    let s = span as i64;
    let table: Arc<[Vec<Image>; 3]> = Arc::new(std::array::from_fn(|root| {
        let deltas: Vec<f64> = (-s..=s).map(|i| i as f64 * step_hz).collect();
        pss_images(root as u8, &deltas)
    }));
    if let Ok(mut c) = cache.lock() {
        c.push((key, Arc::clone(&table)));
    }
    table
}

/// The exact stage of a two-stage search.
struct Rescorer {
    /// For each root and coarse hypothesis, the grid offsets it rescores with their image shifts.
    plan: Vec<Vec<Vec<(usize, i64)>>>,
}

/// Matched-filter bank of the three PSS roots over the carrier-offset grid.
pub struct PssSearcher {
    cfos: Vec<f64>,
    /// Grid indices of the offsets the overlap-save stage searches (all of them without rescoring).
    coarse: Vec<usize>,
    /// conj(FFT_BLOCK(template rotated by cfo)) on its band, zeros elsewhere,
    /// [root * coarse.len() + i].
    filters: Vec<Vec<Complex32>>,
    /// The bins of each filter that may be non-zero (its band widened to whole SIMD quads), as in
    /// `filters`; the products are formed there only.
    bands: Vec<[std::ops::Range<usize>; 2]>,
    template_energy: f32,
    /// Conjugated templates turned by each grid offset, [root][grid]: the exact correlations of the
    /// rescoring and of the odd lags.
    templates: Vec<Vec<[Complex32; TEMPLATE_LEN]>>,
    rescorer: Option<Rescorer>,
    fft: Arc<dyn Fft<f32>>,
    ifft: Arc<dyn Fft<f32>>,
    /// The HALF_BLOCK-point inverse transform of the folded products (`Lags::Even`).
    ifft_half: Arc<dyn Fft<f32>>,
}

impl std::fmt::Debug for PssSearcher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PssSearcher")
            .field("cfos", &self.cfos.len())
            .field("coarse", &self.coarse.len())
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
        let coarse: Vec<usize> = (0..cfos.len())
            .filter(|&g| cfos[g].abs() <= COARSE_SPAN_HZ + 1e-6)
            .collect();
        let mut planner = FftPlanner::new();
        let fft = planner.plan_fft_forward(BLOCK);
        let ifft = planner.plan_fft_inverse(BLOCK);
        let ifft_half = planner.plan_fft_inverse(HALF_BLOCK);
        let mut filters = Vec::with_capacity(3 * coarse.len());
        let mut bands = Vec::with_capacity(3 * coarse.len());
        let mut template_energy = 0.0;
        let templates: [Vec<Complex32>; 3] = std::array::from_fn(|r| pss_template(r as u8));
        for t in &templates {
            template_energy = t.iter().map(|v| v.norm_sqr()).sum();
            for &g in &coarse {
                let mut buf = vec![Complex32::default(); BLOCK];
                for (m, &v) in t.iter().enumerate() {
                    buf[m] = v * turn(cfos[g], m);
                }
                fft.process(&mut buf);
                // Only the template's band is kept (outside it the product is noise and data of
                // the neighbouring subcarriers), rescaled to the whole template's energy so that
                // the noise normalisation holds for every filter alike.
                let band = filter_band(cfos[g]);
                bands.push(quad_aligned(&band));
                let mut kept = vec![Complex32::default(); BLOCK];
                for r in band {
                    kept[r.clone()].copy_from_slice(&buf[r]);
                }
                let e_kept: f32 = kept.iter().map(|v| v.norm_sqr()).sum::<f32>() / BLOCK as f32;
                let e_full: f32 = t.iter().map(|v| v.norm_sqr()).sum();
                let scale = (e_full / e_kept.max(f32::MIN_POSITIVE)).sqrt();
                for v in &mut kept {
                    *v = v.conj() * scale;
                }
                filters.push(kept);
            }
        }
        let rescorer = (coarse.len() < cfos.len()).then(|| {
            let images = image_table(cfg.cfo_step_hz, 2 * n_side as usize);
            let image = |root: usize, g: usize, h: usize| images[root][g + cfos.len() - 1 - h];
            let plan = (0..3)
                .map(|root| {
                    let best: Vec<f32> = (0..cfos.len())
                        .map(|g| {
                            coarse
                                .iter()
                                .map(|&h| image(root, g, h).amplitude)
                                .fold(0.0, f32::max)
                        })
                        .collect();
                    coarse
                        .iter()
                        .map(|&h| {
                            // With the grid neighbours of each: noise moves a coarse peak
                            // along the ridge as well as in lag.
                            let sees =
                                |g: usize| image(root, g, h).amplitude >= IMAGE_MARGIN * best[g];
                            (0..cfos.len())
                                .filter(|&g| {
                                    sees(g)
                                        || (g > 0 && sees(g - 1))
                                        || (g + 1 < cfos.len() && sees(g + 1))
                                })
                                .map(|g| (g, image(root, g, h).shift))
                                .collect()
                        })
                        .collect()
                })
                .collect();
            Rescorer { plan }
        });
        let templates = templates
            .iter()
            .map(|t| {
                cfos.iter()
                    .map(|&f| {
                        let mut c = [Complex32::default(); TEMPLATE_LEN];
                        for (m, (o, &v)) in c.iter_mut().zip(t.iter()).enumerate() {
                            *o = (v * turn(f, m)).conj();
                        }
                        c
                    })
                    .collect()
            })
            .collect();
        Ok(PssSearcher {
            cfos,
            coarse,
            filters,
            bands,
            template_energy,
            templates,
            rescorer,
            fft,
            ifft,
            ifft_half,
        })
    }

    /// The searcher of `cfg`, built once per process and configuration: its filters, exact
    /// templates and rescoring plan cost more to build than the cheaper searches they serve.
    pub fn shared(cfg: &PssSearchConfig) -> Result<Arc<Self>> {
        /// Configurations kept; a caller sweeping more of them builds the others afresh.
        const MAX_CACHED: usize = 8;
        type Cache = Mutex<Vec<((u64, u64), Arc<PssSearcher>)>>;
        static CACHE: OnceLock<Cache> = OnceLock::new();
        let key = (cfg.cfo_max_hz.to_bits(), cfg.cfo_step_hz.to_bits());
        let cache = CACHE.get_or_init(|| Mutex::new(Vec::new()));
        if let Ok(c) = cache.lock() {
            if let Some((_, s)) = c.iter().find(|(k, _)| *k == key) {
                return Ok(Arc::clone(s));
            }
        }
        let searcher = Arc::new(Self::new(cfg)?);
        if let Ok(mut c) = cache.lock() {
            if c.len() < MAX_CACHED {
                c.push((key, Arc::clone(&searcher)));
            }
        }
        Ok(searcher)
    }

    /// The carrier-offset grid, Hz.
    pub fn cfos(&self) -> &[f64] {
        &self.cfos
    }

    /// Correlates `y` (1.92 Msps) with every root and offset and accumulates over half-frames, at
    /// every lag.
    pub fn search(&self, y: &[Complex32]) -> PssSurface {
        self.search_with(y, true, None, Lags::All)
    }

    /// `search` at even lags (HALF_BLOCK): a two-stage search rescores its strongest exactly, a
    /// single-offset one computes their odd neighbours exactly (`fill_odd_lags`). For a search
    /// whose cells are strong against the noise (the screening after cancellation: a cell found
    /// there must show its MIB or CRS).
    pub fn search_even(&self, y: &[Complex32]) -> PssSurface {
        self.search_with(y, true, None, Lags::Even)
    }

    /// `search_even` without the noise floors (`floor` left at 1): for a caller that uses only the
    /// statistic, as the early test does (a wrong early decision costs only time); the medians
    /// cost a selection over the lags of each root.
    pub fn search_without_floor(&self, y: &[Complex32]) -> PssSurface {
        self.search_with(y, false, None, Lags::Even)
    }

    /// `search` of only the roots in `roots`, the others left at 0: a root's values (statistic,
    /// offsets, floor) are exactly those `search` gives, for a third of its cost per root left out.
    /// For a caller that knows which roots its cells have.
    pub fn search_roots(&self, y: &[Complex32], roots: &[usize]) -> PssSurface {
        self.search_with(y, true, Some(roots), Lags::All)
    }

    fn search_with(
        &self,
        y: &[Complex32],
        with_floor: bool,
        roots: Option<&[usize]>,
        lags: Lags,
    ) -> PssSurface {
        let wanted_root = |root: usize| roots.is_none_or(|w| w.contains(&root));
        let n_cfo = self.coarse.len();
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
        let in_band = noise_band(band_hz);
        let n_in_band = in_band.iter().map(ExactSizeIterator::len).sum::<usize>();
        let mut band_energy = 0.0f64;
        let mut full_blocks = 0usize;
        let mut stat: [Vec<f32>; 3] = std::array::from_fn(|_| vec![0.0; HALF_FRAME]);
        let mut cfo_index: [Vec<u16>; 3] = std::array::from_fn(|_| vec![0; HALF_FRAME]);
        let (stride, step) = (lags.stride(), lags.step());
        // Outputs of one block per hypothesis: the even lags of the folded transform, or all.
        let outs = step.div_ceil(stride);
        let mut acc = vec![0.0f32; n_hyp * outs];
        let mut best = vec![0.0f32; outs];
        let mut best_k = vec![0u32; outs];
        let mut blk = vec![Complex32::default(); BLOCK];
        let (ifft, n_prod) = match lags {
            Lags::All => (&self.ifft, BLOCK),
            Lags::Even => (&self.ifft_half, HALF_BLOCK),
        };
        let mut prod = vec![Complex32::default(); n_prod];
        let mut scratch = vec![
            Complex32::default();
            self.fft
                .get_inplace_scratch_len()
                .max(self.ifft.get_inplace_scratch_len())
                .max(self.ifft_half.get_inplace_scratch_len())
        ];
        for lag0 in (0..HALF_FRAME.min(n_lags)).step_by(step) {
            let width = step.min(HALF_FRAME - lag0);
            let width_out = width.div_ceil(stride);
            let mut start = lag0;
            while start < n_lags {
                let first = start == lag0;
                let end = (start + BLOCK).min(y.len());
                blk[..end - start].copy_from_slice(&y[start..end]);
                // Zeros after the capture's end only (a full block overwrites all of it).
                blk[end - start..].fill(Complex32::default());
                self.fft.process_with_scratch(&mut blk, &mut scratch);
                if end - start == BLOCK {
                    band_energy += in_band
                        .iter()
                        .map(|r| band_power(&blk[r.clone()]))
                        .sum::<f64>();
                    full_blocks += 1;
                }
                // Output m of a block is the lag start + stride m.
                let valid = width.min(n_lags - start).div_ceil(stride);
                for (i, ((filt, band), row)) in self
                    .filters
                    .iter()
                    .zip(&self.bands)
                    .zip(acc.chunks_exact_mut(outs))
                    .enumerate()
                {
                    if !wanted_root(i / n_cfo) {
                        continue;
                    }
                    match lags {
                        Lags::All => band_product(&mut prod, &blk, filt, band),
                        Lags::Even => fold_product(&mut prod, &blk, filt, band),
                    }
                    ifft.process_with_scratch(&mut prod, &mut scratch);
                    // The first half-frame stores its sums (no clearing pass over the
                    // accumulators), the others add to them.
                    if first {
                        kernels::norm_sqr_into(&mut row[..valid], &prod[..valid]);
                        row[valid..width_out].fill(0.0);
                    } else {
                        kernels::accumulate_norm_sqr(&mut row[..valid], &prod[..valid]);
                    }
                }
                start += HALF_FRAME;
            }
            // The best carrier offset per root and lag of this range (the first of equal values
            // wins, as in a scan per lag).
            for root in (0..3).filter(|&r| wanted_root(r)) {
                let rows = &acc[root * n_cfo * outs..(root + 1) * n_cfo * outs];
                kernels::argmax_rows(
                    rows,
                    outs,
                    n_cfo,
                    &mut best[..width_out],
                    &mut best_k[..width_out],
                );
                let range = lag0..lag0 + width;
                let counts = count[range.clone()].iter().step_by(stride);
                // Branch-free so that the divisions vectorise; a lag no block reached stays 0 (and
                // so do the odd lags of `Lags::Even` here).
                for ((st, &b), &c) in stat[root][range.clone()]
                    .iter_mut()
                    .step_by(stride)
                    .zip(&best[..width_out])
                    .zip(counts.clone())
                {
                    let q = b / c as f32;
                    *st = if c == 0 { 0.0 } else { q };
                }
                for ((ix, &k), &c) in cfo_index[root][range]
                    .iter_mut()
                    .step_by(stride)
                    .zip(&best_k[..width_out])
                    .zip(counts)
                {
                    if c > 0 {
                        *ix = self.coarse[k as usize] as u16;
                    }
                }
            }
        }
        // A capture shorter than a block falls back to its mean power.
        let sigma2 = if full_blocks > 0 && n_in_band > 0 {
            (band_energy / (full_blocks * n_in_band * BLOCK) as f64) as f32
        } else {
            y.iter().map(|v| v.norm_sqr()).sum::<f32>() / y.len().max(1) as f32
        };
        self.surface(
            y,
            sigma2,
            (stat, cfo_index),
            &count,
            (with_floor, roots, lags),
        )
    }

    /// The surface from the per-root statistics and offsets: normalised by the noise (`sigma2`, the
    /// in-band noise power per sample, measured where the filters look; noise-only
    /// E|Y_k|^2 = sigma^2 * BLOCK per bin and E|c|^2 = sigma^2 * E_t * BLOCK^2 for an unnormalised
    /// FFT pair), the per-root floors (the median, `with_floor`, for the roots searched: `roots`, or
    /// all), and the coherent rescoring when configured.
    fn surface(
        &self,
        y: &[Complex32],
        sigma2: f32,
        (mut stat, mut cfo_index): ([Vec<f32>; 3], [Vec<u16>; 3]),
        count: &[u32],
        (with_floor, roots, lags): (bool, Option<&[usize]>, Lags),
    ) -> PssSurface {
        let noise = (sigma2 * self.template_energy).max(f32::MIN_POSITIVE);
        let norm = noise * (BLOCK * BLOCK) as f32;
        for row in &mut stat {
            for v in row.iter_mut() {
                *v /= norm;
            }
        }
        // Over the lags the overlap-save stage computed.
        let floor: [f64; 3] = std::array::from_fn(|root| {
            if with_floor && roots.is_none_or(|w| w.contains(&root)) {
                let m = match lags {
                    Lags::All => median(&stat[root]),
                    Lags::Even => {
                        median(&stat[root].iter().step_by(2).copied().collect::<Vec<_>>())
                    }
                };
                f64::from(m).max(1e-12)
            } else {
                1.0
            }
        });
        if let Some(r) = &self.rescorer {
            let (stat_x, index_x) = self.rescore(r, y, &stat, &cfo_index, count, (noise, lags));
            stat = stat_x;
            cfo_index = index_x;
        } else if lags == Lags::Even {
            self.fill_odd_lags(y, (&mut stat, &mut cfo_index), count, noise, roots);
        }
        let half_frames = count.iter().copied().filter(|&c| c > 0).min().unwrap_or(0);
        PssSurface {
            cfos: self.cfos.clone(),
            stat,
            cfo_index,
            half_frames,
            floor,
            noise,
        }
    }

    /// The `per_root` strongest lags of each root of `surface` (searched on `y`) rescored coherently
    /// across half-frames at their carrier offset: the half-frames' complex correlations c_j (at
    /// most COHERENT_HALF_FRAMES), each parity class (subframes 0 and 5, which an eNodeB may send
    /// from different antennas) through a zero-padded DFT over j, and
    /// max over bins of (|C_even(b)|^2 + |C_odd(b)|^2) / (K noise). The bins are the residual
    /// carrier offset modulo 200 Hz (the PSS repeats every 5 ms): a phase that turns steadily
    /// from one half-frame to the next, which the non-coherent sum discards with the noise.
    pub fn coherent(
        &self,
        y: &[Complex32],
        surface: &PssSurface,
        per_root: usize,
    ) -> Vec<CoherentPeak> {
        let templates: [Vec<Complex32>; 3] = std::array::from_fn(|r| pss_template(r as u8));
        let mut planner = FftPlanner::new();
        let mut out = Vec::new();
        for (root, stat) in surface.stat.iter().enumerate() {
            for lag in top_lags(stat, per_root, RESCORE_EXCLUSION, 1) {
                if stat[lag] <= 0.0 {
                    continue;
                }
                let f = self.cfos[usize::from(surface.cfo_index[root][lag])];
                let t: Vec<Complex32> = templates[root]
                    .iter()
                    .enumerate()
                    .map(|(m, &v)| v * turn(f, m))
                    .collect();
                let c: Vec<Complex32> = (0..COHERENT_HALF_FRAMES)
                    .map(|j| lag + j * HALF_FRAME)
                    .take_while(|&s| s + TEMPLATE_LEN <= y.len())
                    .map(|s| kernels::conj_dot(&t, &y[s..s + TEMPLATE_LEN]))
                    .collect();
                let k = c.len();
                if k < 2 {
                    continue;
                }
                let bins = (COHERENT_OVERSAMPLING * k.div_ceil(2)).next_power_of_two();
                let fft = planner.plan_fft_forward(bins);
                let mut power = vec![0.0f32; bins];
                for parity in 0..2 {
                    let mut z = vec![Complex32::default(); bins];
                    for (zi, &cj) in z.iter_mut().zip(c.iter().skip(parity).step_by(2)) {
                        *zi = cj;
                    }
                    fft.process(&mut z);
                    for (p, v) in power.iter_mut().zip(&z) {
                        *p += v.norm_sqr();
                    }
                }
                let best = power.iter().copied().fold(0.0f32, f32::max);
                out.push(CoherentPeak {
                    root,
                    lag,
                    stat: f64::from(best) / (k as f64 * f64::from(surface.noise)),
                    bins,
                });
            }
        }
        out
    }

    /// The normalised statistic of root `root` at grid offset `g` and lag `l` with the exact
    /// template, accumulated over the half-frames of `y` (`noise`: sigma^2 * E_t); None for a lag
    /// no half-frame reaches.
    fn exact(
        &self,
        y: &[Complex32],
        (root, g, l): (usize, usize, usize),
        count: &[u32],
        noise: f32,
    ) -> Option<f32> {
        if count[l] == 0 {
            return None;
        }
        let t = &self.templates[root][g];
        let mut sum = 0.0f32;
        let mut s = l;
        while s + TEMPLATE_LEN <= y.len() {
            if let Ok(w) = <&[Complex32; TEMPLATE_LEN]>::try_from(&y[s..s + TEMPLATE_LEN]) {
                sum += kernels::dot_norm_sqr(w, t);
            }
            s += HALF_FRAME;
        }
        Some(sum / (count[l] as f32 * noise))
    }

    /// A search without rescoring: the odd neighbours of the strongest even lags of each root
    /// searched (`roots`, or all) computed exactly at their offset, so that a peak between two even
    /// lags is found at its own lag and strength (HALF_BLOCK).
    fn fill_odd_lags(
        &self,
        y: &[Complex32],
        (stat, cfo_index): (&mut [Vec<f32>; 3], &mut [Vec<u16>; 3]),
        count: &[u32],
        noise: f32,
        roots: Option<&[usize]>,
    ) {
        for root in (0..3).filter(|r| roots.is_none_or(|w| w.contains(r))) {
            for lag in top_lags(&stat[root], RESCORE_PER_ROOT, RESCORE_EXCLUSION, 2) {
                if stat[root][lag] <= 0.0 {
                    continue;
                }
                let g = cfo_index[root][lag];
                for l in [lag + HALF_FRAME - 1, lag + 1].map(|l| l % HALF_FRAME) {
                    if let Some(v) = self.exact(y, (root, usize::from(g), l), count, noise) {
                        stat[root][l] = v;
                        cfo_index[root][l] = g;
                    }
                }
            }
        }
    }

    /// The exact stage: the strongest coarse lags of each root, rescored at every grid offset they
    /// may be an image of, with the exact template at the implied lag (`noise`: sigma^2 * E_t).
    /// The coarse lags are even (HALF_BLOCK): a coarse peak is within a sample of its image's lag,
    /// on the side of its stronger even neighbour.
    fn rescore(
        &self,
        r: &Rescorer,
        y: &[Complex32],
        coarse_stat: &[Vec<f32>; 3],
        coarse_index: &[Vec<u16>; 3],
        count: &[u32],
        (noise, lags): (f32, Lags),
    ) -> ([Vec<f32>; 3], [Vec<u16>; 3]) {
        let mut stat: [Vec<f32>; 3] = std::array::from_fn(|_| vec![0.0; HALF_FRAME]);
        let mut index: [Vec<u16>; 3] = std::array::from_fn(|_| vec![0; HALF_FRAME]);
        let hf = HALF_FRAME as i64;
        for root in 0..3 {
            let coarse_lags = top_lags(
                &coarse_stat[root],
                RESCORE_PER_ROOT,
                RESCORE_EXCLUSION,
                lags.stride(),
            );
            for lag in coarse_lags {
                let g_coarse = usize::from(coarse_index[root][lag]);
                let Some(h) = self.coarse.iter().position(|&g| g == g_coarse) else {
                    continue;
                };
                let side = (lags == Lags::Even).then(|| rescore_side(&coarse_stat[root], lag));
                for &(g, shift) in &r.plan[root][h] {
                    let centre = lag as i64 - shift;
                    let spread = (-RESCORE_LAG_SPREAD..=RESCORE_LAG_SPREAD).chain(side);
                    for d in spread {
                        let l = (centre + d).rem_euclid(hf) as usize;
                        let Some(v) = self.exact(y, (root, g, l), count, noise) else {
                            continue;
                        };
                        if v > stat[root][l] {
                            stat[root][l] = v;
                            index[root][l] = g as u16;
                        }
                    }
                }
            }
        }
        (stat, index)
    }
}

/// The extra lag offset rescored about an image-implied lag from the even coarse lag `lag` of
/// `coarse` (its statistic at even lags): RESCORE_LAG_SPREAD + 1 towards the stronger even
/// neighbour, where the coarse peak's own lag more likely lies.
fn rescore_side(coarse: &[f32], lag: usize) -> i64 {
    let n = coarse.len();
    let (before, after) = (coarse[(lag + n - 2) % n], coarse[(lag + 2) % n]);
    if after > before {
        RESCORE_LAG_SPREAD + 1
    } else {
        -(RESCORE_LAG_SPREAD + 1)
    }
}

/// The product of the block spectrum `blk` and a filter `filt` on its `band`, zeros elsewhere (what
/// the whole block's products would give there, for the cost of a fill).
fn band_product(
    out: &mut [Complex32],
    blk: &[Complex32],
    filt: &[Complex32],
    [pos, neg]: &[std::ops::Range<usize>; 2],
) {
    out[pos.end..neg.start].fill(Complex32::default());
    for r in [pos, neg] {
        kernels::mul_into(&mut out[r.clone()], &blk[r.clone()], &filt[r.clone()]);
    }
}

/// The product of the block spectrum `blk` and a filter `filt` on its `band` (quad-aligned, as
/// `quad_aligned` gives), folded onto HALF_BLOCK bins: out[k] = sum over k' = k mod HALF_BLOCK of
/// blk[k'] filt[k'], zeros where the band has no bin. Its HALF_BLOCK-point inverse transform is
/// the BLOCK-point one's even outputs.
fn fold_product(
    out: &mut [Complex32],
    blk: &[Complex32],
    filt: &[Complex32],
    [pos, neg]: &[std::ops::Range<usize>; 2],
) {
    // The band's negative frequencies land at neg.start - HALF_BLOCK .. HALF_BLOCK; the two parts
    // overlap where a band is wider than half the bins.
    let neg_lo = neg.start.saturating_sub(HALF_BLOCK);
    let pos_end = pos.end.min(HALF_BLOCK);
    if pos_end < neg_lo {
        out[pos_end..neg_lo].fill(Complex32::default());
    }
    kernels::mul_into(&mut out[..pos_end], &blk[..pos_end], &filt[..pos_end]);
    let split = pos_end.max(neg_lo);
    kernels::mul_into(
        &mut out[split..HALF_BLOCK],
        &blk[split + HALF_BLOCK..BLOCK],
        &filt[split + HALF_BLOCK..BLOCK],
    );
    for k in neg_lo..split {
        out[k] += blk[k + HALF_BLOCK] * filt[k + HALF_BLOCK];
    }
}

/// Half-width of a coarse filter's band about its offset, Hz: the PSS's 31 subcarriers plus two of
/// the 15 kHz-wide main lobes that the 128-sample window gives every subcarrier.
const FILTER_HALF_WIDTH_HZ: f64 = PSS_HALF_WIDTH_HZ + 30e3;

/// The FFT_BLOCK bins within FILTER_HALF_WIDTH_HZ of `f_hz` (|f_hz| small against the search rate),
/// as the non-negative and the negative frequencies' ranges.
fn filter_band(f_hz: f64) -> [std::ops::Range<usize>; 2] {
    let bin = SEARCH_RATE_HZ / BLOCK as f64;
    let hi = ((f_hz + FILTER_HALF_WIDTH_HZ) / bin).floor() as i64;
    let lo = ((f_hz - FILTER_HALF_WIDTH_HZ) / bin).ceil() as i64;
    let b = BLOCK as i64 / 2 - 1;
    let (hi, lo) = (hi.clamp(0, b) as usize, lo.clamp(-b, 0));
    [0..hi + 1, (BLOCK as i64 + lo) as usize..BLOCK]
}

/// `band` widened to whole quads of bins (the SIMD kernels' unit): the non-negative range's end
/// rounded up, the negative range's start down. The bins added hold zeros in the filter.
fn quad_aligned(band: &[std::ops::Range<usize>; 2]) -> [std::ops::Range<usize>; 2] {
    let pos_end = band[0].end.next_multiple_of(4).min(BLOCK);
    let neg_start = (band[1].start / 4 * 4).max(pos_end);
    [0..pos_end, neg_start..BLOCK]
}

/// The FFT_BLOCK bins within +-`band_hz` of DC, as the non-negative and the negative frequencies'
/// ranges (bin BLOCK / 2, at +-960 kHz, in neither).
fn noise_band(band_hz: f64) -> [std::ops::Range<usize>; 2] {
    let bin = SEARCH_RATE_HZ / BLOCK as f64;
    let within = |k: usize| k as f64 * bin <= band_hz;
    let pos = (0..BLOCK / 2).take_while(|&k| within(k)).count();
    let neg = (1..BLOCK / 2).take_while(|&k| within(k)).count();
    [0..pos, BLOCK - neg..BLOCK]
}

/// sum |x|^2 in f64, with four partial sums (one serial chain of f64 additions would bound it by
/// their latency).
fn band_power(x: &[Complex32]) -> f64 {
    let mut acc = [0.0f64; 4];
    let (quads, rest) = x.as_chunks::<4>();
    for q in quads {
        for (a, v) in acc.iter_mut().zip(q) {
            *a += f64::from(v.norm_sqr());
        }
    }
    let tail: f64 = rest.iter().map(|v| f64::from(v.norm_sqr())).sum();
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// The key of `f32::total_cmp` as an unsigned integer: integers ordered as the values are.
fn total_order_key(x: f32) -> u32 {
    let b = x.to_bits();
    // Negative values: all bits flipped (larger magnitude, smaller key); others: sign bit set.
    if b >> 31 == 1 {
        !b
    } else {
        b | 1 << 31
    }
}

/// The median (element len / 2 in ascending order) of `v` by selection on integer keys: the value
/// sorting by `f32::total_cmp` gives, in linear time.
fn median(v: &[f32]) -> f32 {
    let mut keys: Vec<u32> = v.iter().map(|&x| total_order_key(x)).collect();
    if keys.is_empty() {
        return 0.0;
    }
    let mid = keys.len() / 2;
    let (_, &mut k, _) = keys.select_nth_unstable(mid);
    let b = if k >> 31 == 1 { k & !(1 << 31) } else { !k };
    f32::from_bits(b)
}

/// e^(j 2 pi f m / fs) at the search rate.
fn turn(f_hz: f64, m: usize) -> Complex32 {
    let ph = 2.0 * std::f64::consts::PI * f_hz * m as f64 / SEARCH_RATE_HZ;
    Complex32::from_polar(1.0, ph as f32)
}

/// The indices of the `n` largest values of `v` among every `stride`-th (from 0: the lags a
/// `Lags` search computed), each at least `exclusion` + 1 (circularly) from a larger one taken
/// before it.
fn top_lags(v: &[f32], n: usize, exclusion: usize, stride: usize) -> Vec<usize> {
    // Keys that sort as the values do, largest first (ties by index), with the index in the low
    // bits: selection and sorting then compare integers, not values looked up through indices.
    let mut order: Vec<u64> = v
        .iter()
        .enumerate()
        .step_by(stride.max(1))
        .map(|(i, &x)| (u64::from(!total_order_key(x)) << 32) | i as u64)
        .collect();
    // Only the best few hundred can matter: partial selection first.
    let keep = (n * (2 * exclusion + 1) * 4).min(order.len());
    if keep > 0 && keep < order.len() {
        order.select_nth_unstable(keep - 1);
        order.truncate(keep);
    }
    order.sort_unstable();
    let mut out: Vec<usize> = Vec::with_capacity(n);
    for i in order
        .into_iter()
        .map(|k| (k & u64::from(u32::MAX)) as usize)
    {
        if out.len() >= n {
            break;
        }
        let near = out.iter().any(|&j| {
            let d = i.abs_diff(j);
            d.min(v.len() - d) <= exclusion
        });
        if !near {
            out.push(i);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_template_is_its_own_image_at_zero_offset() {
        for root in 0..3 {
            let im = pss_images(root, &[0.0])[0];
            assert_eq!(im.shift, 0);
            assert!((im.amplitude - 1.0).abs() < 1e-3, "{im:?}");
        }
    }

    /// The coarse offsets reach every grid offset through an image no weaker than the
    /// COARSE_SPAN_HZ documentation says (0.68 in amplitude, 3.4 dB).
    #[test]
    fn images_cover_the_grid() {
        let s = PssSearcher::new(&PssSearchConfig::default()).expect("default config");
        let r = s
            .rescorer
            .as_ref()
            .expect("the default grid is searched in two stages");
        let images = image_table(5e3, 2 * (s.cfos.len() / 2));
        let n = s.cfos.len();
        let mut worst = 1.0f32;
        for (root, table) in images.iter().enumerate() {
            for g in 0..n {
                let best = s
                    .coarse
                    .iter()
                    .map(|&h| table[g + n - 1 - h].amplitude)
                    .fold(0.0, f32::max);
                worst = worst.min(best);
                // Every grid offset is rescored from the coarse offset that sees it best.
                assert!(
                    r.plan[root].iter().flatten().any(|&(gg, _)| gg == g),
                    "root {root} offset {} never rescored",
                    s.cfos[g]
                );
            }
        }
        assert!(worst >= 0.67, "worst image amplitude {worst}");
        let sizes: Vec<usize> = r.plan.iter().flatten().map(Vec::len).collect();
        println!("rescored offsets per coarse offset: {sizes:?}");
    }

    /// The folded product's HALF_BLOCK-point inverse transform is the BLOCK-point inverse
    /// transform's even outputs, for every filter band of the default search and of the
    /// single-offset one.
    #[test]
    fn folded_transform_gives_the_even_outputs() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(5);
        for cfg in [PssSearchConfig::default(), PssSearchConfig::single_offset()] {
            let s = PssSearcher::new(&cfg).expect("valid config");
            let mut blk: Vec<Complex32> = (0..BLOCK)
                .map(|_| Complex32::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)))
                .collect();
            s.fft.process(&mut blk);
            for (filt, band) in s.filters.iter().zip(&s.bands) {
                let mut full = vec![Complex32::default(); BLOCK];
                band_product(&mut full, &blk, filt, band);
                s.ifft.process(&mut full);
                let mut half = vec![Complex32::new(9.0, 9.0); HALF_BLOCK];
                fold_product(&mut half, &blk, filt, band);
                s.ifft_half.process(&mut half);
                let scale = full.iter().map(|v| v.norm()).fold(0.0f32, f32::max);
                for (m, h) in half.iter().enumerate() {
                    let err = (h - full[2 * m]).norm();
                    assert!(
                        err <= 1e-5 * scale,
                        "band {band:?} output {m}: {err} of {scale}"
                    );
                }
            }
        }
    }

    /// A search at even lags finds a PSS whose body starts at an odd lag at that lag (as the search
    /// at every lag does), with the value the exact correlation gives there.
    #[test]
    fn even_lag_search_finds_a_peak_at_an_odd_lag_exactly() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(8);
        let s = PssSearcher::new(&PssSearchConfig::single_offset()).expect("valid config");
        let t = pss_template(1);
        let mut y: Vec<Complex32> = (0..4 * HALF_FRAME)
            .map(|_| Complex32::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)))
            .collect();
        let body = 4321;
        for j in 0..4 {
            for (m, &v) in t.iter().enumerate() {
                y[body + j * HALF_FRAME + m] += v * 0.3;
            }
        }
        let even = s.search_even(&y);
        let all = s.search(&y);
        let argmax = |v: &[f32]| {
            v.iter()
                .enumerate()
                .fold((0, 0.0f32), |b, (l, &x)| if x > b.1 { (l, x) } else { b })
        };
        let (lag, v) = argmax(&even.stat[1]);
        assert_eq!(lag, body);
        assert_eq!(argmax(&all.stat[1]).0, body);
        let count: Vec<u32> = (0..HALF_FRAME)
            .map(|l| ((y.len() - TEMPLATE_LEN - l) / HALF_FRAME + 1) as u32)
            .collect();
        let exact = s
            .exact(&y, (1, 0, body), &count, even.noise)
            .expect("a lag every half-frame reaches");
        assert!((v - exact).abs() <= 1e-4 * exact, "{v} against {exact}");
    }

    #[test]
    fn two_stage_search_finds_a_pss_far_off_the_coarse_span() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(3);
        let s = PssSearcher::new(&PssSearchConfig::default()).expect("default config");
        for (root, f) in [(0u8, 95e3), (1, -95e3), (2, 61e3), (0, -37e3)] {
            let t = pss_template(root);
            let mut y: Vec<Complex32> = (0..4 * HALF_FRAME)
                .map(|_| Complex32::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)))
                .collect();
            let body = 1234;
            for j in 0..4 {
                for (m, &v) in t.iter().enumerate() {
                    let n = body + j * HALF_FRAME + m;
                    y[n] += v * 0.5 * turn(f, n);
                }
            }
            let surf = s.search(&y);
            let (lag, v) = surf.stat[usize::from(root)]
                .iter()
                .enumerate()
                .fold((0, 0.0f32), |b, (l, &v)| if v > b.1 { (l, v) } else { b });
            let g = usize::from(surf.cfo_index[usize::from(root)][lag]);
            assert_eq!(lag, body, "root {root} at {f} Hz: stat {v}");
            assert!(
                (surf.cfos[g] - f).abs() <= 2.5e3,
                "found {} Hz for {f}",
                surf.cfos[g]
            );
        }
    }
}
