//! Blind LTE cell acquisition: every FDD cell in a capture with its identity, frame timing, carrier
//! offset and MIB, integrating over the whole capture so that weak cells are found.
//!
//! Stages (all at 1.92 Msps, the central 6 RB): resample -> PSS search over roots and carrier offsets
//! with half-frame accumulation -> per peak, SSS decision (N_ID_1, subframe parity, CP) -> CRS
//! refinement of carrier offset and timing -> PBCH/MIB, soft-combined over frames.

pub mod cancel;
pub mod delay;
pub mod demod;
pub(crate) mod kernels;
pub mod mib;
pub(crate) mod pss_search;
pub mod refine;
pub mod sync;
pub mod threshold;

use crate::dsp::halfband::decimate_pow2;
use crate::dsp::resample::resample_fft;
use crate::lte::numerology::CyclicPrefix;
use crate::lte::{PhichDuration, PhichResource};
use crate::{Complex32, Error, Result};
use pss_search::{
    PssSearchConfig, PssSearcher, PssSurface, HALF_FRAME, SEARCH_RATE_HZ, TEMPLATE_LEN,
};
use serde::{Deserialize, Serialize};

/// Lowest capture rate accepted: the central 6 RB need 1.92 Msps (TS 36.211 table 6.12-1, N = 128).
pub const MIN_SAMPLE_RATE_HZ: f64 = 1.92e6;
/// The PSS lags within this many samples (1.92 Msps) of a found peak of the same root belong to it
/// (main lobe and the first sidelobes of the ZC autocorrelation, plus a little delay spread).
const PEAK_EXCLUSION: usize = 4;
/// When a PSS peak yields no confirmed cell, this many other carrier offsets of it are examined
/// (`shadowed`). A peak of the surface is one offset per lag, and PEAK_EXCLUSION merges lags across
/// offsets: two cells of one N_ID_2 ~2 samples apart can put a Zadoff-Chu image (-80 kHz for -7 kHz,
/// lag +2) above their own offset, which then hides the true one (docs/acquisition.md, pairs).
/// Two: the images on either side of the ridge (measured: the runner-ups of the two failing trials
/// were the true offset, then the image on the other side).
const GHOST_RETRIES: usize = 2;
/// An SSS decision counts only if its metric beats the best other N_ID_1 by this ratio; under noise
/// the best of 336 hypotheses beats the runner-up by < 1.3 in 99% of trials (measured, 40 ms captures).
const SSS_MIN_RATIO: f64 = 1.3;
/// False-alarm probability of the CRS presence test (`refine::Refined::crs_presence`, Gamma(K, 1)/K
/// without the cell's CRS) that every cell without a CRC-passing MIB must pass. It is needed because a
/// strong cell's PSS sidelobes and Zadoff-Chu images pass the PSS threshold, and a sector-like SSS
/// hypothesis at that timing can pass SSS_MIN_RATIO, but such a phantom has no CRS; a real cell's
/// statistic is 1.45x its noise expectation at -10 dB per RE (measured: docs/acquisition.md, step 8).
/// 1e-4 per candidate leaves room for the delay search's maximum.
const CRS_FALSE_ALARM: f64 = 1e-4;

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

/// Half the width of the central 6 RB, Hz: 36 subcarriers of 15 kHz (TS 36.211 6.12) carry PSS, SSS,
/// PBCH and the CRS the acquisition uses; the decimator must keep them plus the carrier offset.
const CENTRAL_6RB_HALF_WIDTH_HZ: f64 = 540e3;
/// The half-band cascade keeps at most this much of the 1.92 Msps band flat, Hz: beyond it the last
/// stage's transition (up to 1.92 MHz - passband) gets narrow and its filter long, and the FFT
/// resampler (exact to +-960 kHz) is the cheaper choice (carrier searches beyond +-260 kHz).
const MAX_HALFBAND_PASS_HZ: f64 = 800e3;

/// Rounds of cancellation and search after the first search. Each round cancels every cell found so
/// far; a round that finds nothing ends them. Three rounds reach a cell under three others, more
/// than the cases (two cells of one N_ID_2, a cell 6 dB under another, three cells) need.
const CANCEL_ROUNDS: usize = 3;
/// Lags per root rescored coherently over half-frames after the full search: the strongest of the
/// non-coherent surface, where a cell that its threshold misses by a few tenths still ranks.
const COHERENT_PER_ROOT: usize = 8;

/// Half-frames of the early (sequential) search: the wide search over the first 10 ms only, a quarter
/// of its cost on a 40 ms capture. If its strongest peak passes EARLY_FALSE_ALARM_SHARE's threshold,
/// the single-offset search at that peak's offset over the whole capture, for the roots of the early
/// peaks only, finds their cells, as early termination does in GNSS acquisition; the cancellation
/// rounds find the cells of the other roots that agree with them (CFO_COMMON_TOL_HZ). The result
/// stands only if every cell in it has a CRC-passing MIB. K = 2 should pass from about -6 dB per-RE SNR (estimate: threshold 12.4
/// against a mean of 1 + 62 SNR over the 62 PSS REs); weaker captures take the full search, as before.
const EARLY_HALF_FRAMES: usize = 2;
/// The early test's false-alarm probability as a share of the full search's: its threshold follows
/// the same Gamma(K, 1)/K law with EFFECTIVE_CELL_FRACTION over the whole grid, at a hundred times
/// smaller probability. At K = 2 the law is optimistic (measured over 1000 noise-only 10 ms
/// captures: 3.1% above its 1% threshold, 0.2% above its 0.1%, none above its 0.01% = 12.4), so a
/// share of 0.01 is what keeps the early test at or below a tenth of the full search's 1%
/// (`early_threshold_holds_on_noise`). A wrong early pass costs only time: without a decoded MIB the
/// full search runs.
const EARLY_FALSE_ALARM_SHARE: f64 = 0.01;
/// The early search is tried only on captures at least this many times its length: on shorter ones
/// it saves too little to pay for itself when it fails.
const EARLY_MIN_CAPTURE_RATIO: usize = 3;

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

/// The k of a ratio 2^k (k >= 1), if it is one.
fn pow2_stages(ratio: f64) -> Option<u32> {
    let r = ratio.round();
    ((ratio - r).abs() < 1e-9
        && r >= 2.0
        && r <= f64::from(u32::MAX)
        && (r as u32).is_power_of_two())
    .then(|| (r as u32).trailing_zeros())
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
    let passband = CENTRAL_6RB_HALF_WIDTH_HZ + cfg.cfo_max_hz.abs();
    let mut y = if (ratio - 1.0).abs() < 1e-12 {
        x.to_vec()
    } else if let Some(stages) = pow2_stages(ratio).filter(|_| passband <= MAX_HALFBAND_PASS_HZ) {
        decimate_pow2(x, fs, stages, passband)?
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
    let mean = mean(&y);
    for v in &mut y {
        *v -= mean;
    }
    let searcher = PssSearcher::shared(&PssSearchConfig {
        cfo_max_hz: cfg.cfo_max_hz,
        cfo_step_hz: cfg.cfo_step_hz,
    })?;
    let tol = FRAME_START_TOLERANCE / ratio;
    let mut cells: Vec<CellReport> = Vec::new();
    let n_grid = searcher.cfos().len();
    if let Some((early, theta_early)) = early_surface(&searcher, &y, cfg.false_alarm) {
        // The single-offset search at the strongest early peak's offset over the whole capture,
        // for the roots of the early peaks at that offset only: a peak's lag over 10 ms can be a
        // few samples from its lag over the whole capture (measured: up to 3 on the RTL-SDR
        // captures), and the SSS timing search starts from the lag. Its peaks are held to the
        // full grid's threshold, so no cell is reported that the full search would not have passed
        // at that offset; the cells of the other roots are the cancellation rounds' to find.
        let step = cfg.cfo_step_hz.abs();
        let cfo_of =
            |(r, l, _): (usize, usize, f32)| early.cfos[usize::from(early.cfo_index[r][l])];
        // Strongest first: the first peak is the surface's maximum.
        let early_peaks = peaks(&early, theta_early, 4 * cfg.max_cells);
        if let Some(common) = early_peaks.first().map(|&p| cfo_of(p)) {
            let mut roots: Vec<usize> = early_peaks
                .iter()
                .filter(|&&p| (cfo_of(p) - common).abs() <= CFO_COMMON_TOL_HZ + step)
                .map(|&(r, _, _)| r)
                .collect();
            roots.sort_unstable();
            roots.dedup();
            let narrow = research_searcher()?;
            let turned = kernels::rotated(&y, -common, SEARCH_RATE_HZ, 0.0);
            let surface = narrow.search_roots(&turned, &roots);
            let theta = grid_threshold(surface.half_frames, n_grid, cfg.false_alarm);
            let turned = Some(turned.as_slice());
            let candidates = peaks(&surface, theta, 4 * cfg.max_cells);
            examine_candidates(
                &y, turned, &surface, candidates, theta, common, true, cfg, tol, &mut cells,
            );
            tracing::debug!(common, ?roots, found = cells.len(), "early search");
        }
        // Two half-frames do not always put a cell's own offset above its Zadoff-Chu images
        // (ghosts tens of kHz off, nearly as strong for some roots), and a ghost's offset can still
        // give an SSS-confirmed wrong cell (measured: 4 of 200 trials at -6 dB). And the
        // single-offset surface is not the wide search's (band-limited filter at every lag, not
        // exact rescoring of the top lags): on the srsRAN PCI 301 vector it passes an SSS-confirmed
        // phantom PCI 302 that the wide search does not. A CRC-passing MIB proves a cell, so the
        // early result stands only if every cell in it has one; otherwise the full search decides,
        // exactly as before.
        if cells.is_empty() || cells.iter().any(|c| c.mib.is_none()) {
            cells.clear();
        }
    }
    if cells.is_empty() {
        let surface = searcher.search(&y);
        let theta = grid_threshold(surface.half_frames, n_grid, cfg.false_alarm);
        let mut candidates = peaks(&surface, theta, 4 * cfg.max_cells);
        // Weak cells: lags that the non-coherent threshold misses, passed by their coherent sum.
        for p in searcher.coherent(&y, &surface, COHERENT_PER_ROOT) {
            let theta_c = coherent_threshold(p.bins, n_grid, cfg.false_alarm);
            let near = candidates.iter().any(|q| {
                let d = p.lag.abs_diff(q.1);
                q.0 == p.root && d.min(HALF_FRAME - d) <= PEAK_EXCLUSION
            });
            tracing::debug!(
                root = p.root,
                lag = p.lag,
                stat = p.stat,
                theta_c,
                near,
                "coherent pss"
            );
            if p.stat >= theta_c && !near {
                candidates.push((p.root, p.lag, surface.stat[p.root][p.lag]));
            }
        }
        examine_candidates(
            &y, None, &surface, candidates, theta, 0.0, true, cfg, tol, &mut cells,
        );
    }
    if !cells.is_empty() {
        cancellation_rounds(&y, cfg, tol, &mut cells)?;
    }
    for c in &mut cells {
        c.frame_start_sample *= ratio;
    }
    cells.sort_by(|a, b| b.psr.total_cmp(&a.psr));
    Ok(cells)
}

/// The mean of `y` (non-empty), from eight partial sums of its interleaved floats: one running
/// complex sum is a chain of dependent additions, bound by their latency.
fn mean(y: &[Complex32]) -> Complex32 {
    let floats: &[f32] = bytemuck::cast_slice(y);
    let (octs, rest) = floats.as_chunks::<8>();
    let mut acc = [0.0f32; 8];
    for o in octs {
        for (a, &v) in acc.iter_mut().zip(o) {
            *a += v;
        }
    }
    let mut sum = Complex32::new(
        (acc[0] + acc[2]) + (acc[4] + acc[6]),
        (acc[1] + acc[3]) + (acc[5] + acc[7]),
    );
    for p in rest.chunks_exact(2) {
        sum += Complex32::new(p[0], p[1]);
    }
    sum / y.len().max(1) as f32
}

/// The detection threshold on the normalised statistic of `half_frames` accumulated half-frames for a
/// false-alarm probability `pfa` over a search of all roots, lags and `n_cfos` carrier offsets.
fn grid_threshold(half_frames: u32, n_cfos: usize, pfa: f64) -> f64 {
    let cells_searched = (3 * n_cfos * HALF_FRAME) as f64 * EFFECTIVE_CELL_FRACTION;
    threshold::normalised_threshold(half_frames, pfa / cells_searched)
}

/// The threshold of the coherent stage (`PssSearcher::coherent`, Gamma(2, 1)/2 per bin under noise)
/// for a false-alarm probability `pfa` over every root, lag, one of `n_cfos` offsets and Doppler
/// bin: the `bins` of a transform zero-padded COHERENT_OVERSAMPLING times hold about
/// bins / COHERENT_OVERSAMPLING independent ones; half the bins are counted.
fn coherent_threshold(bins: usize, n_cfos: usize, pfa: f64) -> f64 {
    let cells = (3 * n_cfos * HALF_FRAME) as f64 * EFFECTIVE_CELL_FRACTION * (bins / 2) as f64;
    threshold::normalised_threshold(2, pfa / cells)
}

/// The detection threshold on a surface's normalised statistic for a false-alarm probability `pfa`
/// over the whole surface.
fn surface_threshold(surface: &PssSurface, pfa: f64) -> f64 {
    grid_threshold(surface.half_frames, surface.cfos.len(), pfa)
}

/// The searcher after cancellation, at the strongest cell's carrier offset alone: the cells agree
/// within CFO_COMMON_TOL_HZ (typically a few hundred Hz: eNodeB error and Doppler), and 2 kHz off
/// costs |sinc(2 kHz * 66.7 us)|^2 = 0.25 dB, less than three offsets over +-2 kHz would cost in
/// time (a third of the residual search each).
fn research_searcher() -> Result<std::sync::Arc<PssSearcher>> {
    PssSearcher::shared(&PssSearchConfig::single_offset())
}

/// The early search: the wide search over the first EARLY_HALF_FRAMES half-frames of `y` (without
/// noise floors: only its peaks' places count), with its threshold (EARLY_FALSE_ALARM_SHARE of
/// `pfa`), if its strongest peak passes that; else None (also for captures too short to gain).
fn early_surface(searcher: &PssSearcher, y: &[Complex32], pfa: f64) -> Option<(PssSurface, f64)> {
    let n = EARLY_HALF_FRAMES * HALF_FRAME + TEMPLATE_LEN - 1;
    if y.len() < EARLY_MIN_CAPTURE_RATIO * n {
        return None;
    }
    let surface = searcher.search_without_floor(&y[..n]);
    let theta = surface_threshold(&surface, pfa * EARLY_FALSE_ALARM_SHARE);
    let (root, lag, s) = strongest(&surface)?;
    tracing::debug!(theta, s, root, lag, "early pss peak");
    (f64::from(s) >= theta).then_some((surface, theta))
}

/// The largest value of a surface: (root, lag, value); of equal values the last, as
/// `Iterator::max_by` takes.
fn strongest(surface: &PssSurface) -> Option<(usize, usize, f32)> {
    let mut best: Option<(usize, usize, f32)> = None;
    for (root, stat) in surface.stat.iter().enumerate() {
        for (lag, &s) in stat.iter().enumerate() {
            if best.is_none_or(|b| s.total_cmp(&b.2).is_ge()) {
                best = Some((root, lag, s));
            }
        }
    }
    best
}

/// The peaks of `surface` above `theta`, strongest first, at most `limit`; a lag within
/// PEAK_EXCLUSION of a stronger peak of the same root belongs to that peak.
fn peaks(surface: &PssSurface, theta: f64, limit: usize) -> Vec<(usize, usize, f32)> {
    let mut above: Vec<(usize, usize, f32)> = surface
        .stat
        .iter()
        .enumerate()
        .flat_map(|(root, stat)| {
            stat.iter()
                .enumerate()
                .filter(|&(_, &s)| f64::from(s) >= theta)
                .map(move |(lag, &s)| (root, lag, s))
        })
        .collect();
    above.sort_by(|a, b| b.2.total_cmp(&a.2));
    let mut out: Vec<(usize, usize, f32)> = Vec::new();
    for p in above {
        if out.len() >= limit {
            break;
        }
        let near = out.iter().any(|q| {
            let d = p.1.abs_diff(q.1);
            q.0 == p.0 && d.min(HALF_FRAME - d) <= PEAK_EXCLUSION
        });
        if !near {
            out.push(p);
        }
    }
    out
}

/// Examines the peaks of `surface` (searched on `y` turned by -`cfo_base`, which `turned` holds if
/// given) on `y`, adding every confirmed cell to `cells` (timing at 1.92 Msps).
///
/// After cancellation (`first` false) two things differ. A known PCI found again is the residue of
/// its own imperfect cancellation (multipath, gain error), not a better measurement: it is dropped.
/// And the residual is no longer white noise (data REs, cancellation residues), so the threshold's
/// false-alarm law does not hold there: a new cell counts only with a CRC-passing MIB or its own CRS
/// (CRS_FALSE_ALARM; the MIB alone was the rule before the CRS test: the Amarisoft and HackRF captures
/// gave one SSS-confirmed phantom each without any rule, and give none with the CRS test, while a real
/// cell 9 dB under another, whose MIB fails, is found: test `cell_9db_under_another_found_by_its_crs_without_mib`).
#[allow(clippy::too_many_arguments)]
fn examine_candidates(
    y: &[Complex32],
    turned: Option<&[Complex32]>,
    surface: &PssSurface,
    candidates: Vec<(usize, usize, f32)>,
    theta: f64,
    cfo_base: f64,
    first: bool,
    cfg: &AcquireConfig,
    start_tol: f64,
    cells: &mut Vec<CellReport>,
) {
    tracing::debug!(
        candidates = candidates.len(),
        half_frames = surface.half_frames,
        cfos = surface.cfos.len(),
        "pss surface"
    );
    let floors = surface.floor;
    let step = surface
        .cfos
        .windows(2)
        .map(|w| w[1] - w[0])
        .fold(0.0f64, f64::max);
    // Each peak is examined at most once; a few more than max_cells allow for rejected candidates.
    for candidate in candidates {
        // The peak's own offset first; if it gives no cell, its other offsets (`shadowed`).
        let mut tried: Vec<f64> = Vec::new();
        let mut next = Some(candidate);
        while let Some((root, lag, s)) = next.take() {
            if cells.len() >= cfg.max_cells {
                return;
            }
            let coarse = cfo_base + surface.cfos[usize::from(surface.cfo_index[root][lag])];
            tried.push(coarse);
            // The strongest confirmed cell fixes the receiver's carrier offset for all others; a
            // grid point farther than the tolerance plus one step cannot hold a cell that agrees
            // with it.
            let reference = cells.first().map(|c| c.cfo_hz);
            if reference.is_some_and(|r| (coarse - r).abs() > CFO_COMMON_TOL_HZ + step) {
                continue;
            }
            let psr = f64::from(s) / floors[root];
            // A candidate at the surface's own offset starts from the copy already turned by it. A
            // cell with a CRC-passing MIB is proven; any other must show its CRS (CRS_FALSE_ALARM).
            let pre = turned.filter(|_| coarse == cfo_base);
            let found = examine(
                y, pre, root as u8, lag, coarse, psr, start_tol, reference, true,
            );
            if found.is_empty() && tried.len() <= GHOST_RETRIES {
                // About the merged peak's own lag, so that a retry does not walk off it.
                next = shadowed(surface, theta, (root, candidate.1), cfo_base, &tried, step);
                if let Some((_, l, v)) = next {
                    tracing::debug!(
                        root,
                        lag,
                        coarse,
                        next_lag = l,
                        stat = v,
                        "no cell: next offset of the peak"
                    );
                }
            }
            for cell in found {
                if cells.len() >= cfg.max_cells {
                    break;
                }
                match cells.iter_mut().find(|c| c.pci == cell.pci) {
                    // The same cell again (a multipath echo, or a neighbouring offset): keep the
                    // stronger.
                    Some(c) if !first || c.psr >= cell.psr => {}
                    Some(c) => *c = cell,
                    None => cells.push(cell),
                }
            }
        }
    }
}

/// The strongest lag above `theta` within PEAK_EXCLUSION of `lag` (root `root`) whose offset is
/// another ridge than every offset in `tried` (farther than CFO_COMMON_TOL_HZ plus a grid `step`):
/// a peak that `peaks` merged into the one at `lag` although it lies at another carrier offset
/// (`cfo_base` plus the surface's grid). None if there is none.
fn shadowed(
    surface: &PssSurface,
    theta: f64,
    (root, lag): (usize, usize),
    cfo_base: f64,
    tried: &[f64],
    step: f64,
) -> Option<(usize, usize, f32)> {
    let stat = &surface.stat[root];
    let mut best: Option<(usize, usize, f32)> = None;
    for d in 0..=2 * PEAK_EXCLUSION {
        let l = (lag + HALF_FRAME + d - PEAK_EXCLUSION) % HALF_FRAME;
        let v = stat[l];
        let f = cfo_base + surface.cfos[usize::from(surface.cfo_index[root][l])];
        let other = tried
            .iter()
            .all(|t| (f - t).abs() > CFO_COMMON_TOL_HZ + step);
        if f64::from(v) >= theta && other && best.is_none_or(|b| v > b.2) {
            best = Some((root, l, v));
        }
    }
    best
}

/// Successive cancellation: the known signals of every cell found so far are subtracted and the
/// residual searched again about the common carrier offset, so that a cell under a stronger one
/// (same N_ID_2 at nearly the same timing, or a PBCH drowned by a neighbour's) is found; a cell
/// found without a MIB is examined again with the others cancelled.
fn cancellation_rounds(
    y: &[Complex32],
    cfg: &AcquireConfig,
    start_tol: f64,
    cells: &mut Vec<CellReport>,
) -> Result<()> {
    let narrow = research_searcher()?;
    for _ in 0..CANCEL_ROUNDS {
        let mut residual = y.to_vec();
        for c in cells.iter() {
            cancel::cancel_cell(&mut residual, SEARCH_RATE_HZ, c);
        }
        for i in 0..cells.len() {
            if cells[i].mib.is_some() {
                continue;
            }
            // The residual plus this cell's own known part back: y with only the others removed.
            let mut others = y.to_vec();
            for (j, c) in cells.iter().enumerate() {
                if j != i {
                    cancel::cancel_cell(&mut others, SEARCH_RATE_HZ, c);
                }
            }
            if let Some(again) = reexamine(&others, &cells[i], start_tol) {
                if again.mib.is_some() {
                    cells[i] = again;
                }
            }
        }
        if cells.len() >= cfg.max_cells {
            break;
        }
        let common = cells[0].cfo_hz;
        let turned = kernels::rotated(&residual, -common, SEARCH_RATE_HZ, 0.0);
        // At even lags (then their strongest exactly): a cell found here is proven by its MIB or
        // its CRS, not by the threshold alone.
        let surface = narrow.search_even(&turned);
        let before = cells.len();
        let theta = surface_threshold(&surface, cfg.false_alarm);
        let candidates = peaks(&surface, theta, 4 * cfg.max_cells);
        examine_candidates(
            &residual,
            Some(turned.as_slice()),
            &surface,
            candidates,
            theta,
            common,
            false,
            cfg,
            start_tol,
            cells,
        );
        if cells.len() == before {
            break;
        }
    }
    Ok(())
}

/// `cell` examined again in `y` from its own PSS timing and carrier offset.
fn reexamine(y: &[Complex32], cell: &CellReport, start_tol: f64) -> Option<CellReport> {
    let num = crate::lte::Numerology::central_6rb(cell.cp);
    let l = crate::lte::pss::pss_symbol_in_slot(cell.cp);
    let body = cell.frame_start_sample + num.symbol_body_start(l) as f64;
    let lag = (body.round() as i64).rem_euclid(HALF_FRAME as i64) as usize;
    examine(
        y,
        None,
        cell.n_id_2,
        lag,
        cell.cfo_hz,
        cell.psr,
        start_tol,
        Some(cell.cfo_hz),
        false,
    )
    .into_iter()
    .find(|again| again.pci == cell.pci)
}

/// From one PSS peak to its cells (two when two cells of its N_ID_2 share it), each dropped if the
/// SSS does not confirm it, its carrier offset disagrees with `reference` (the strongest cell's) by
/// more than CFO_COMMON_TOL_HZ, or (`need_crs`) it decodes no MIB and its CRS fails the presence
/// test. `turned`, if given, is `y` already turned by -`coarse_cfo` (`kernels::rotated`, the same
/// values).
#[allow(clippy::too_many_arguments)]
fn examine(
    y: &[Complex32],
    turned: Option<&[Complex32]>,
    n_id_2: u8,
    lag: usize,
    coarse_cfo: f64,
    psr: f64,
    start_tol: f64,
    reference: Option<f64>,
    need_crs: bool,
) -> Vec<CellReport> {
    let yc = match turned {
        Some(t) => t.to_vec(),
        None => kernels::rotated(y, -coarse_cfo, SEARCH_RATE_HZ, 0.0),
    };
    let found = sync::detect_sss(&yc, n_id_2, lag, SSS_MIN_RATIO as f32);
    let last = found.len().saturating_sub(1);
    let mut yc = Some(yc);
    let mut cells = Vec::with_capacity(found.len());
    for (i, sync) in found.into_iter().enumerate() {
        // The last candidate takes the turned copy itself, the others a copy of it.
        let own = if i == last { yc.take() } else { yc.clone() };
        let Some(mut own) = own else {
            break;
        };
        if let Some(c) = confirm(
            &mut own, sync, coarse_cfo, psr, start_tol, reference, need_crs,
        ) {
            cells.push(c);
        }
    }
    cells
}

/// One SSS decision `sync` on `yc` (`y` turned by -`coarse_cfo`, turned further here) to a cell
/// report, or None (see `examine`).
fn confirm(
    yc: &mut [Complex32],
    sync: sync::SyncResult,
    coarse_cfo: f64,
    psr: f64,
    start_tol: f64,
    reference: Option<f64>,
    need_crs: bool,
) -> Option<CellReport> {
    tracing::debug!(
        n_id_2 = sync.n_id_2,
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
    // A cell sharing its PSS with another measures its residual offset on its own signals.
    let residual = if sync.shared_peak {
        refine::sss_crs_cfo(yc, pci, sync.cp, sync.frame_start).unwrap_or(sync.cfo_residual_hz)
    } else {
        sync.cfo_residual_hz
    };
    // Rotations compose: turning the already turned copy by the correction alone.
    kernels::rotate(yc, -residual, SEARCH_RATE_HZ, 0.0);
    let r = refine::refine(yc, pci, sync.cp, sync.frame_start);
    tracing::debug!(
        pci,
        sss_frame_start = sync.frame_start,
        dtau = r.dtau,
        dcfo = r.dcfo_hz,
        cfo_sigma = r.cfo_sigma_hz,
        crs = r.crs_presence,
        crs_slots = r.crs_slot_presence,
        "refined"
    );
    let cfo = coarse_cfo + residual + r.dcfo_hz;
    if reference.is_some_and(|f| (cfo - f).abs() > CFO_COMMON_TOL_HZ) {
        tracing::debug!(
            pci,
            cfo,
            "rejected: carrier offset unlike the strongest cell's"
        );
        return None;
    }
    let frame_len = (2 * HALF_FRAME) as f64;
    let mut frame_start = (sync.frame_start + r.dtau).rem_euclid(frame_len);
    if frame_start > frame_len - start_tol {
        frame_start -= frame_len;
    }
    kernels::rotate(yc, -r.dcfo_hz, SEARCH_RATE_HZ, 0.0);
    let mib = mib::decode_mib(yc, pci, sync.cp, frame_start);
    if need_crs && mib.is_none() && !r.crs_present(CRS_FALSE_ALARM) {
        tracing::debug!(
            pci,
            crs = r.crs_presence,
            slots = r.crs_slot_presence,
            "rejected: no CRS"
        );
        return None;
    }
    Some(CellReport {
        pci,
        n_id_1: sync.n_id_1,
        n_id_2: sync.n_id_2,
        frame_start_sample: frame_start,
        sfn: mib.map(|m| m.sfn_first),
        cfo_hz: cfo,
        psr,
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

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_distr::StandardNormal;

    /// The early threshold is at least ten times stricter than the full search's 1% false-alarm
    /// rate on noise: over 1000 noise-only captures of EARLY_HALF_FRAMES half-frames (the sample
    /// rate and grid of the default search) at most one passes it, and their 99.9th percentile is
    /// below it.
    #[test]
    fn early_threshold_holds_on_noise() {
        const TRIALS: usize = 1000;
        let searcher = PssSearcher::shared(&PssSearchConfig::default()).unwrap();
        let n_grid = searcher.cfos().len();
        let n = EARLY_HALF_FRAMES * HALF_FRAME + TEMPLATE_LEN - 1;
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(11);
        let mut maxima: Vec<f32> = (0..TRIALS)
            .map(|_| {
                let y: Vec<Complex32> = (0..n)
                    .map(|_| {
                        Complex32::new(
                            rng.sample::<f32, _>(StandardNormal),
                            rng.sample::<f32, _>(StandardNormal),
                        )
                    })
                    .collect();
                strongest(&searcher.search_without_floor(&y)).unwrap().2
            })
            .collect();
        maxima.sort_by(f32::total_cmp);
        let k = EARLY_HALF_FRAMES as u32;
        let theta_early = grid_threshold(k, n_grid, 1e-2 * EARLY_FALSE_ALARM_SHARE);
        let p999 = f64::from(maxima[TRIALS * 999 / 1000 - 1]);
        let passed = maxima
            .iter()
            .filter(|&&m| f64::from(m) >= theta_early)
            .count();
        println!(
            "K = {k}: median {} p99.9 {p999} max {}; early threshold {theta_early}; \
             {passed} of {TRIALS} pass it",
            maxima[TRIALS / 2],
            maxima[TRIALS - 1]
        );
        assert!(
            p999 < theta_early,
            "99.9th percentile {p999} >= {theta_early}"
        );
        assert!(
            passed <= 1,
            "{passed} of {TRIALS} noise captures took the early path"
        );
    }

    /// A surface of root 0 over the default grid with `(lag, grid index, value)` set, the rest 0.
    fn surface_with(points: &[(usize, u16, f32)]) -> PssSurface {
        let cfos: Vec<f64> = (-20..=20).map(|i| f64::from(i) * 5e3).collect();
        let mut stat: [Vec<f32>; 3] = std::array::from_fn(|_| vec![0.0; HALF_FRAME]);
        let mut cfo_index: [Vec<u16>; 3] = std::array::from_fn(|_| vec![0; HALF_FRAME]);
        for &(lag, g, v) in points {
            stat[0][lag] = v;
            cfo_index[0][lag] = g;
        }
        PssSurface {
            cfos,
            stat,
            cfo_index,
            half_frames: 7,
            floor: [1.0; 3],
            noise: 1.0,
        }
    }

    /// The measured case (seed 91000022 of acquire_pairs): the image at -80 kHz, lag 1604 (16.1)
    /// hides the cells' own -5 kHz peak at lag 1602 (15.6) from `peaks`; `shadowed` gives that
    /// peak back, then the image on the other side (+70 kHz, 12.0), and nothing at an offset tried
    /// already, below the threshold or beyond PEAK_EXCLUSION.
    #[test]
    fn shadowed_gives_the_other_offsets_of_a_merged_peak() {
        let s = surface_with(&[
            (1604, 4, 16.1),
            (1603, 4, 12.8),
            (1602, 19, 15.6),
            (1601, 19, 14.4),
            (1600, 34, 12.0),
            (1597, 20, 3.0),
            (1596, 19, 30.0),
        ]);
        let theta = 4.47;
        let merged = peaks(&s, theta, 32);
        assert!(!merged.iter().any(|p| p.1 == 1602), "{merged:?}");
        assert!(merged.iter().any(|p| p.1 == 1596), "{merged:?}");
        let step = 5e3;
        let first = shadowed(&s, theta, (0, 1604), 0.0, &[-80e3], step);
        assert_eq!(first, Some((0, 1602, 15.6)));
        let second = shadowed(&s, theta, (0, 1604), 0.0, &[-80e3, -5e3], step);
        assert_eq!(second, Some((0, 1600, 12.0)));
        assert_eq!(
            shadowed(&s, theta, (0, 1604), 0.0, &[-80e3, -5e3, 70e3], step),
            None
        );
        // A single-offset surface has no other offset.
        let single = surface_with(&[(1604, 20, 16.1), (1602, 20, 15.6)]);
        assert_eq!(shadowed(&single, theta, (0, 1604), 0.0, &[0.0], step), None);
    }

    /// Two cells of one N_ID_2 at equal power, -4 dB per RE, 0.9 us apart (acquire_pairs' trial of
    /// seed 91000022, drawn the same way): both are found with their frame timing, where the
    /// Zadoff-Chu image of their shared peak used to give neither.
    #[test]
    fn equal_pair_behind_a_zc_image_is_found() {
        use crate::synth::{generate, CellSpec, SynthConfig};
        const FS: f64 = 7.68e6;
        let mut rng = rand::rngs::StdRng::seed_from_u64(91_000_022);
        let n_id_2 = rng.gen_range(0..3u16);
        let a = rng.gen_range(0..168u16);
        let mut b = rng.gen_range(0..167u16);
        if b >= a {
            b += 1;
        }
        let cfo = rng.gen_range(-20e3..20e3);
        let base = rng.gen_range(0.0..200.0);
        let mut strong = CellSpec::new(3 * a + n_id_2, 25);
        strong.cfo = cfo;
        strong.delay = base;
        strong.sfn = rng.gen_range(0..1024);
        let mut weak = CellSpec::new(3 * b + n_id_2, 25);
        weak.cfo = cfo + 100.0 * rng.gen_range(-1.0..1.0);
        weak.delay = base + 0.9e-6 * FS;
        weak.sfn = rng.gen_range(0..1024);
        let cfg = SynthConfig {
            sample_rate: Some(FS),
            duration_ms: 40.0,
            snr_db: Some(-4.0),
            seed: 91_000_022,
            center_frequency: Some(1.955e9),
            datetime: None,
            start_offset: rng.gen_range(0..76_800u64),
            datatype: Default::default(),
            carrier_phase: false,
            cells: vec![strong, weak],
        };
        let (x, truth) = generate(&cfg, "pair").unwrap();
        assert_eq!(
            truth.cells.iter().map(|c| c.pci).collect::<Vec<_>>(),
            [465, 111]
        );
        let cells = acquire(&x, FS, &AcquireConfig::default()).unwrap();
        let frame = FS * 0.01;
        for tc in &truth.cells {
            let hit = cells.iter().any(|c| {
                let d = (c.frame_start_sample - tc.frame_start_sample).rem_euclid(frame);
                c.pci == tc.pci && d.min(frame - d) <= 0.5
            });
            assert!(hit, "PCI {} not found: {cells:?}", tc.pci);
        }
    }
}
