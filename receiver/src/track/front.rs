//! The tracker's CRS front end: per CRS symbol, the carrier removed by a table of NCO phasors (rebuilt
//! once per frame, not stepped per sample), one FFT, and only the pilot bins read out and combined.

use super::paths::{DelayEstimate, PathFitter, Pilots};
use crate::dsp::simd::{self, Lanes};
use crate::lte::crs::CRS_STEP;
use crate::lte::numerology::Numerology;
use crate::Complex32;
use num_complex::Complex64;
use rustfft::{Fft, FftPlanner};
use std::sync::Arc;

/// NCO table entries taken exactly (sin/cos) every this many samples, the f64 recurrence between
/// them: its drift over 64 steps (~1e-14 rad) is far below f32's resolution of the product.
const NCO_EXACT_EVERY: usize = 64;

/// Frequencies of the subcarriers `offset + 6 m` (one port's CRS in one symbol), and the same as
/// runs of uniform spacing (either side of DC), where bins and frequencies both step by 6.
#[derive(Debug)]
struct Layout {
    offset: usize,
    freqs: Vec<f64>,
    runs: Vec<LayoutRun>,
}

#[derive(Debug, Clone, Copy)]
struct LayoutRun {
    bin0: usize,
    f0: f64,
    start: usize,
    len: usize,
}

/// The coherent sum of the CRS symbols that share a pilot pattern and port (ports never mix: each
/// antenna has its own channel).
#[derive(Debug)]
struct Group {
    port: u8,
    layout: usize,
    values: Vec<Complex32>,
}

/// FFT, NCO table, pilot layouts and the frame's pilots, kept between frames.
pub(crate) struct Front {
    num: Numerology,
    fft: Arc<dyn Fft<f32>>,
    buf: Vec<Complex32>,
    scratch: Vec<Complex32>,
    nco: Vec<Complex32>,
    nco_w: f64,
    scale: f64,
    layouts: Vec<Layout>,
    groups: Vec<Group>,
    tmp: Vec<Complex32>,
    ramp: Vec<Complex32>,
    gathered: Vec<Complex32>,
    /// The pilots' phase ramp step (rad per pilot) with its phasor and that phasor to the LANES-th.
    ramp_step: (f64, Complex64, Complex64),
    /// Steering phasors at the first path's delay per layout (real, imaginary parts), reused by every
    /// symbol of that layout.
    steer_re: Vec<f64>,
    steer_im: Vec<f64>,
    /// Port 0's pilots of every symbol of the frame, back to back, with each symbol's body start
    /// (capture samples) and layout: the carrier loops read the first path's phase per symbol.
    port0: Vec<Complex32>,
    port0_meta: Vec<(f64, usize)>,
    fitter: PathFitter,
}

impl std::fmt::Debug for Front {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Front")
            .field("fft_size", &self.num.fft_size)
            .field("layouts", &self.layouts.len())
            .finish_non_exhaustive()
    }
}

impl Front {
    pub(crate) fn new(num: &Numerology) -> Self {
        let n = num.fft_size;
        let fft = FftPlanner::new().plan_fft_forward(n);
        let scratch = vec![Complex32::default(); fft.get_inplace_scratch_len()];
        Front {
            num: num.clone(),
            fft,
            buf: vec![Complex32::default(); n],
            scratch,
            nco: vec![Complex32::new(1.0, 0.0); n],
            nco_w: 0.0,
            scale: 1.0 / (n as f64).sqrt(),
            layouts: Vec::new(),
            groups: Vec::new(),
            tmp: Vec::new(),
            ramp: Vec::new(),
            gathered: Vec::new(),
            ramp_step: (f64::NAN, Complex64::new(1.0, 0.0), Complex64::new(1.0, 0.0)),
            steer_re: Vec::new(),
            steer_im: Vec::new(),
            port0: Vec::new(),
            port0_meta: Vec::new(),
            fitter: PathFitter::default(),
        }
    }

    /// Starts a frame with the NCO at `w` rad per sample: the table holds exp(-j w n) over one FFT
    /// window; each symbol's own start phase is applied to its pilots after the FFT (a constant
    /// factor commutes with it).
    pub(crate) fn start_frame(&mut self, w: f64) {
        self.groups.clear();
        self.port0.clear();
        self.port0_meta.clear();
        if w == self.nco_w {
            return;
        }
        self.nco_w = w;
        let step = Complex64::from_polar(1.0, -w);
        let mut ph = Complex64::new(1.0, 0.0);
        for (i, v) in self.nco.iter_mut().enumerate() {
            if i % NCO_EXACT_EVERY == 0 {
                ph = Complex64::from_polar(1.0, -w * i as f64);
            }
            *v = Complex32::new(ph.re as f32, ph.im as f32);
            ph *= step;
        }
    }

    /// Demodulates the FFT window `x` (fft_size samples) with the frame's NCO table.
    pub(crate) fn demod(&mut self, x: &[Complex32]) {
        simd::cmul(&mut self.buf, x, &self.nco);
        self.fft
            .process_with_scratch(&mut self.buf, &mut self.scratch);
    }

    fn layout(&mut self, offset: usize, count: usize) -> usize {
        if let Some(i) = self
            .layouts
            .iter()
            .position(|l| l.offset == offset && l.freqs.len() == count)
        {
            return i;
        }
        let mut runs: Vec<LayoutRun> = Vec::new();
        let mut freqs = Vec::with_capacity(count);
        for m in 0..count {
            let k = offset + CRS_STEP * m;
            let (bin, f) = (
                self.num.bin_of_subcarrier(k),
                self.num.subcarrier_freq_index(k) as f64,
            );
            freqs.push(f);
            match runs.last_mut() {
                Some(r)
                    if r.bin0 + CRS_STEP * r.len == bin
                        && r.f0 + (CRS_STEP * r.len) as f64 == f =>
                {
                    r.len += 1
                }
                _ => runs.push(LayoutRun {
                    bin0: bin,
                    f0: f,
                    start: m,
                    len: 1,
                }),
            }
        }
        self.layouts.push(Layout {
            offset,
            freqs,
            runs,
        });
        self.layouts.len() - 1
    }

    /// Reads out the pilots of one port of the demodulated symbol: received * conj(pilot) * `c` (the
    /// symbol's NCO start phase and the FFT's scale), the window's fraction `wf` (rad per subcarrier)
    /// undone as a linear phase; then adds them to their group, turned to the group's phase first
    /// (the frame's 20-40 symbols become 2-4 of the same total SNR, so the path fit costs a tenth;
    /// the carrier phase between symbols does not matter, the channel's shape over 10 ms does).
    pub(crate) fn add_pilots(
        &mut self,
        port: u8,
        offset: usize,
        crs: &[Complex32],
        c: Complex64,
        wf: f64,
        body: f64,
    ) {
        let li = self.layout(offset, crs.len());
        let lay = &self.layouts[li];
        let c = c * self.scale;
        self.tmp.clear();
        self.tmp.resize(crs.len(), Complex32::default());
        self.ramp.resize(crs.len(), Complex32::default());
        self.gathered.resize(crs.len(), Complex32::default());
        // The ramp's step exp(j wf CRS_STEP) (and its LANES-th power) is the same for both runs and,
        // as the ports of a symbol share wf, for the next call: computed once per symbol.
        let dphi = wf * CRS_STEP as f64;
        if self.ramp_step.0 != dphi {
            self.ramp_step = (
                dphi,
                Complex64::from_polar(1.0, dphi),
                Complex64::from_polar(1.0, dphi * simd::LANES as f64),
            );
        }
        let (_, s1, s4) = self.ramp_step;
        for r in &lay.runs {
            let (a, e) = (r.start, r.start + r.len);
            // exp(j wf f) times the symbol's constant along the run, computed apart (independent
            // recurrences) so that the product loop below has no chain through its iterations; the
            // run's bins (every CRS_STEP-th) gathered first so that it runs on contiguous slices.
            let p0 = c * Complex64::from_polar(1.0, wf * r.f0);
            simd::phasors_f32(&mut self.ramp[a..e], Lanes::from_phasors(p0, s1, s4));
            let bins = self.buf[r.bin0..].iter().step_by(CRS_STEP);
            for (g, &y) in self.gathered[a..e].iter_mut().zip(bins) {
                *g = y;
            }
            simd::cmul_conj_mul(
                &mut self.tmp[a..e],
                &self.gathered[a..e],
                &crs[a..e],
                &self.ramp[a..e],
            );
        }
        if port == 0 {
            self.port0.extend_from_slice(&self.tmp);
            self.port0_meta.push((body, li));
        }
        match self
            .groups
            .iter_mut()
            .find(|g| g.port == port && g.layout == li)
        {
            Some(g) => {
                let cr = simd::cdot_conj(&self.tmp, &g.values);
                let rot = if cr.norm() > 0.0 {
                    cr.conj() / cr.norm()
                } else {
                    Complex32::new(1.0, 0.0)
                };
                simd::caxpy(&mut g.values, &self.tmp, rot);
            }
            None => self.groups.push(Group {
                port,
                layout: li,
                values: self.tmp.clone(),
            }),
        }
    }

    /// The paths of the frame's combined pilots over delays [lo, hi] (see `paths::estimate_paths`).
    pub(crate) fn estimate(&mut self, lo: f64, hi: f64, min_snr: f64) -> Option<DelayEstimate> {
        let pilots: Vec<Pilots<'_>> = self
            .groups
            .iter()
            .map(|g| Pilots {
                freqs: &self.layouts[g.layout].freqs,
                values: &g.values,
            })
            .collect();
        self.fitter
            .estimate(&pilots, self.num.fft_size as f64, lo, hi, min_snr)
    }

    /// Port 0's complex amplitude of a path at `delay` (samples) in each symbol of the frame, with
    /// the symbol's body start.
    pub(crate) fn port0_amplitudes(&mut self, delay: f64) -> Vec<(f64, Complex32)> {
        let theta = std::f64::consts::TAU * delay / self.num.fft_size as f64;
        // The steering vector exp(j theta f) of each layout, once: the symbols of a layout share
        // it (laid out per layout at `base[li]`).
        let mut base = Vec::with_capacity(self.layouts.len());
        let mut len = 0;
        for lay in &self.layouts {
            base.push(len);
            len += lay.freqs.len();
        }
        self.steer_re.resize(len, 0.0);
        self.steer_im.resize(len, 0.0);
        for (lay, &b0) in self.layouts.iter().zip(&base) {
            for r in &lay.runs {
                let (a, e) = (b0 + r.start, b0 + r.start + r.len);
                let lanes = Lanes::new(
                    Complex64::new(1.0, 0.0),
                    theta * r.f0,
                    theta * CRS_STEP as f64,
                );
                simd::phasor_table(&mut self.steer_re[a..e], &mut self.steer_im[a..e], lanes);
            }
        }
        let mut at = 0;
        self.port0_meta
            .iter()
            .map(|&(body, li)| {
                let lay = &self.layouts[li];
                let vals = &self.port0[at..at + lay.freqs.len()];
                at += lay.freqs.len();
                let b0 = base[li];
                let a: Complex64 = lay
                    .runs
                    .iter()
                    .map(|r| {
                        let (s, e) = (r.start, r.start + r.len);
                        simd::table_dot(
                            &vals[s..e],
                            &self.steer_re[b0 + s..b0 + e],
                            &self.steer_im[b0 + s..b0 + e],
                        )
                    })
                    .sum();
                (body, Complex32::new(a.re as f32, a.im as f32))
            })
            .collect()
    }
}
