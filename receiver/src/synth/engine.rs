//! OFDM synthesis of a multi-cell capture: per cell and OFDM symbol, the channel applied on the grid
//! in the frequency domain, one IFFT of the capture's size per placement, rotation, summation, noise.
//!
//! Placement: a cell's transmit subframe i (i = 0 is subframe 0 of frame `sfn`, sent at capture
//! time -start_offset) has its symbol l at capture index `q = i*S - start_offset + symbol_start(l)`;
//! the symbol lands at `q + n`, n the integer part of the earliest path's delay (in samples), and the
//! rest of every path's delay is a phase ramp across the subcarriers. A path whose residual delay exceeds
//! [`LONG_PATH_SAMPLES_PER_CP`] of the short CP would wrap inside the FFT window, so it gets its own
//! placement (one more IFFT). When a drifting delay moves n by one sample between two symbols, one
//! sample at that boundary is doubled or left empty (inside the CP, which the receiver discards).

use super::channel::{add_frequency_response, Channel, Path};
use super::noise::Awgn;
use super::rotator::Rotator;
use super::source::GridSource;
use crate::lte::{Numerology, OfdmModulator, ResourceGrid};
use crate::{Complex32, Error, Result};
use num_complex::Complex64;

/// Fraction of the short cyclic prefix (144 Ts) up to which a path's delay beyond its symbol's placement
/// is synthesised as a cyclic shift. A receiver's FFT window sits inside the CP; a path within the CP
/// leaves its FFT window exactly a cyclic shift (TS 36.211 6.12: the CP exists for that), beyond it the
/// wrap would put the path's tail at the window's start.
pub const LONG_PATH_SAMPLES_PER_CP: f64 = 1.0;

/// One cell as the engine sees it.
pub struct SynthCell {
    /// Fills the cell's grids (one per port).
    pub source: Box<dyn GridSource>,
    /// The cell's paths as a function of time.
    pub channel: Box<dyn Channel>,
    /// Amplitude (sqrt of linear relative power) applied to every port.
    pub amplitude: f32,
    /// Complex weight of each port before the ports are summed (one per port).
    pub port_weights: Vec<Complex32>,
    /// Carrier rotation in the capture, Hz: the receiver's frequency offset plus the cell's Doppler.
    pub rotation_hz: f64,
    /// SFN of the frame whose subframe 0 is transmitted at capture time -start_offset.
    pub sfn: u16,
}

impl std::fmt::Debug for SynthCell {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SynthCell")
            .field("numerology", self.source.numerology())
            .field("amplitude", &self.amplitude)
            .field("port_weights", &self.port_weights)
            .field("rotation_hz", &self.rotation_hz)
            .field("sfn", &self.sfn)
            .finish()
    }
}

/// A placement group: paths sharing one IFFT, at integer offset `offset` samples.
#[derive(Debug, Clone, PartialEq)]
struct Group {
    offset: i64,
    /// (residual delay in samples beyond `offset`, gain).
    terms: Vec<(f64, Complex64)>,
}

struct CellState {
    cell: SynthCell,
    num_cap: Numerology,
    freq_index: Vec<i64>,
    modulator: OfdmModulator,
    rotator: Rotator,
    grids: Vec<ResourceGrid>,
    combined: Vec<Complex32>,
    freq: Vec<Complex32>,
    sym: Vec<Complex32>,
    paths: Vec<Path>,
    /// Paths of the next symbol, computed once (the channel may be expensive), with its q.
    pending: Option<i64>,
    groups: Vec<Group>,
    /// Frequency responses of `groups`, reused while the groups do not change (static channels).
    cached_groups: Vec<Group>,
    cached_h: Vec<Vec<Complex32>>,
    next_sf: i64,
    next_l: usize,
}

/// Streams a capture block by block (one capture subframe at a time) in constant memory.
pub struct Synthesizer {
    fs: f64,
    fft_cap: usize,
    start_offset: i64,
    total: u64,
    emitted: u64,
    cells: Vec<CellState>,
    acc: Vec<Complex32>,
    acc_base: i64,
    noise: Option<Awgn>,
}

impl std::fmt::Debug for Synthesizer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Synthesizer")
            .field("fs", &self.fs)
            .field("fft_cap", &self.fft_cap)
            .field("start_offset", &self.start_offset)
            .field("total", &self.total)
            .field("emitted", &self.emitted)
            .finish()
    }
}

/// The capture numerology of a cell: its N_RB and CP, with the capture's FFT size.
pub fn capture_numerology(cell: &Numerology, fft_cap: usize) -> Numerology {
    Numerology {
        n_rb: cell.n_rb,
        cp: cell.cp,
        fft_size: fft_cap,
    }
}

impl Synthesizer {
    /// A synthesizer of `total_samples` samples at `sample_rate` (= fft_cap * 15 kHz), whose first
    /// sample is `start_offset` samples after the (zero-delay) start of each cell's frame `sfn`.
    /// `noise`: white noise added to every sample (None: clean).
    pub fn new(
        sample_rate: f64,
        fft_cap: usize,
        start_offset: u64,
        total_samples: u64,
        cells: Vec<SynthCell>,
        noise: Option<Awgn>,
    ) -> Result<Self> {
        let start_offset =
            i64::try_from(start_offset).map_err(|_| Error::invalid("start offset", "too large"))?;
        let mut states = Vec::with_capacity(cells.len());
        for mut cell in cells {
            let num = cell.source.numerology().clone();
            if num.fft_size > fft_cap {
                return Err(Error::invalid(
                    "sample rate",
                    format!(
                        "{sample_rate} Hz is too low for a {} PRB cell (needs >= {} Hz)",
                        num.n_rb,
                        num.sample_rate_hz()
                    ),
                ));
            }
            let ports = cell.source.ports();
            if cell.port_weights.len() != ports {
                return Err(Error::invalid(
                    "port weights",
                    format!("{} weights for {} ports", cell.port_weights.len(), ports),
                ));
            }
            let num_cap = capture_numerology(&num, fft_cap);
            let freq_index = (0..num.n_sc())
                .map(|k| num.subcarrier_freq_index(k))
                .collect();
            let s = num_cap.samples_per_subframe() as i64;
            // Start with the subframe that begins at or before capture index 0 for the longest path.
            let mut paths = Vec::new();
            cell.channel
                .paths_at(-(start_offset as f64) / sample_rate, &mut paths);
            let dmax = paths
                .iter()
                .map(|p| p.delay_s * sample_rate)
                .fold(0.0_f64, f64::max);
            let next_sf = ((start_offset as f64 - dmax) / s as f64).floor() as i64 - 1;
            let max_sym = num_cap.cp_len(0) + fft_cap;
            states.push(CellState {
                modulator: OfdmModulator::new(&num_cap),
                rotator: Rotator::new(cell.rotation_hz, sample_rate, max_sym),
                grids: (0..ports).map(|_| ResourceGrid::new(&num)).collect(),
                combined: vec![Complex32::default(); num.n_sc()],
                freq: vec![Complex32::default(); num.n_sc()],
                sym: vec![Complex32::default(); max_sym],
                paths,
                pending: None,
                groups: Vec::new(),
                cached_groups: Vec::new(),
                cached_h: Vec::new(),
                next_sf,
                next_l: 0,
                freq_index,
                num_cap,
                cell,
            });
        }
        Ok(Synthesizer {
            fs: sample_rate,
            fft_cap,
            start_offset,
            total: total_samples,
            emitted: 0,
            cells: states,
            acc: Vec::new(),
            acc_base: 0,
            noise,
        })
    }

    /// Total samples of the capture.
    pub fn total_samples(&self) -> u64 {
        self.total
    }

    /// Samples per block (one subframe at the capture rate).
    pub fn block_len(&self) -> usize {
        self.fft_cap * 15
    }

    /// Writes the next block (at most one subframe of samples) into `out`; returns false when the
    /// capture is complete (then `out` is empty).
    pub fn next_block(&mut self, out: &mut Vec<Complex32>) -> Result<bool> {
        out.clear();
        let remaining = self.total - self.emitted;
        if remaining == 0 {
            return Ok(false);
        }
        let len = (self.block_len() as u64).min(remaining) as usize;
        let end = self.acc_base + len as i64;
        if self.acc.len() < len {
            self.acc.resize(len, Complex32::default());
        }
        for c in &mut self.cells {
            c.fill_until(
                end,
                self.start_offset,
                self.fs,
                &mut self.acc,
                self.acc_base,
            );
        }
        out.extend_from_slice(&self.acc[..len]);
        if let Some(n) = &mut self.noise {
            n.add_to(out);
        }
        self.acc.drain(..len);
        self.acc_base = end;
        self.emitted += len as u64;
        Ok(true)
    }
}

impl CellState {
    /// Capture index of the nominal (zero-delay) start of the next symbol.
    fn next_q(&self, start_offset: i64) -> i64 {
        let s = self.num_cap.samples_per_subframe() as i64;
        self.next_sf * s - start_offset + self.num_cap.symbol_start(self.next_l) as i64
    }

    /// Synthesises every symbol of this cell whose placement starts before capture index `end`.
    fn fill_until(
        &mut self,
        end: i64,
        start_offset: i64,
        fs: f64,
        acc: &mut Vec<Complex32>,
        acc_base: i64,
    ) {
        loop {
            let q = self.next_q(start_offset);
            if self.pending != Some(q) {
                self.cell.channel.paths_at(q as f64 / fs, &mut self.paths);
                self.pending = Some(q);
            }
            let earliest = self
                .paths
                .iter()
                .map(|p| p.delay_s * fs)
                .fold(f64::INFINITY, f64::min);
            let base = if earliest.is_finite() {
                earliest.floor() as i64
            } else {
                0
            };
            if q + base >= end {
                return;
            }
            self.symbol(q, base, fs, acc, acc_base);
            self.next_l += 1;
            if self.next_l == self.num_cap.symbols_per_subframe() {
                self.next_l = 0;
                self.next_sf += 1;
            }
        }
    }

    fn symbol(&mut self, q: i64, base: i64, fs: f64, acc: &mut Vec<Complex32>, acc_base: i64) {
        let l = self.next_l;
        if l == 0 {
            let sfn = (i64::from(self.cell.sfn) + self.next_sf.div_euclid(10)).rem_euclid(1024);
            let sf = self.next_sf.rem_euclid(10);
            // Both values are reduced modulo 1024 and 10 above: the casts cannot truncate.
            self.cell
                .source
                .subframe(sfn as u16, sf as u8, &mut self.grids);
        }
        // Ports combined once per symbol: every port sees the same paths, each with its own weight.
        let amp = self.cell.amplitude;
        self.combined.fill(Complex32::default());
        for (g, &w) in self.grids.iter().zip(&self.cell.port_weights) {
            let wa = w * amp;
            for (c, &x) in self.combined.iter_mut().zip(g.symbol(l)) {
                *c += x * wa;
            }
        }
        // Group paths by placement.
        self.groups.clear();
        let cp_short = self.num_cap.cp_len(1) as f64;
        for p in &self.paths {
            let d = p.delay_s * fs;
            let resid = d - base as f64;
            let (offset, r) = if resid > LONG_PATH_SAMPLES_PER_CP * cp_short {
                let n = d.floor() as i64;
                (n, d - n as f64)
            } else {
                (base, resid)
            };
            match self.groups.iter_mut().find(|g| g.offset == offset) {
                Some(g) => g.terms.push((r, p.gain)),
                None => self.groups.push(Group {
                    offset,
                    terms: vec![(r, p.gain)],
                }),
            }
        }
        if self.groups != self.cached_groups {
            self.cached_h.clear();
            for g in &self.groups {
                let mut h = vec![Complex32::default(); self.freq_index.len()];
                add_frequency_response(&g.terms, &self.freq_index, self.num_cap.fft_size, &mut h);
                self.cached_h.push(h);
            }
            self.cached_groups.clone_from(&self.groups);
        }
        let len =
            self.num_cap.cp_len(l % self.num_cap.cp.symbols_per_slot()) + self.num_cap.fft_size;
        for (g, h) in self.cached_groups.iter().zip(&self.cached_h) {
            for ((f, &c), &hk) in self.freq.iter_mut().zip(&self.combined).zip(h) {
                *f = c * hk;
            }
            self.modulator
                .modulate_symbol(l, &self.freq, &mut self.sym[..len]);
            let p = q + g.offset;
            // Samples before the current block were emitted already (capture start): skip them.
            let skip = (acc_base - p).max(0) as usize;
            if skip >= len {
                continue;
            }
            let start = (p + skip as i64 - acc_base) as usize;
            if acc.len() < start + len - skip {
                acc.resize(start + len - skip, Complex32::default());
            }
            self.rotator.rotate_add(
                p + skip as i64,
                &self.sym[skip..len],
                &mut acc[start..start + len - skip],
            );
        }
    }
}
