//! Tracking of acquired cells and their pseudoranges: per cell and per 10 ms frame, the CRS of every
//! subframe over the full bandwidth gives the first-arriving-path delay (DLL) and the carrier phase
//! and frequency (FLL-assisted PLL); C/N0 and lock are judged on the same estimates.

pub mod bias;
pub mod buffer;
mod front;
pub mod offline;
pub(crate) mod paths;
pub mod pseudorange;
pub mod reacquire;

use crate::lte::crs::{crs_symbols_in_slot, CrsTable};
use crate::lte::numerology::{CyclicPrefix, Numerology, STANDARD_N_RB, SUBCARRIER_SPACING_HZ};
use crate::time::Timestamp;
use crate::{Complex32, Error, Result};
use front::Front;
use numerics::SPEED_OF_LIGHT_M_S;
use pseudorange::{pseudorange_m, time_of_sample};
use serde::{Deserialize, Serialize};

/// Settings of the trackers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackConfig {
    /// DLL gain per frame (first order, 10 ms update): 0.5 gives a noise bandwidth of ~33 Hz, fast
    /// enough for 1 g of UAV acceleration with the carrier aiding the rate.
    pub dll_gain: f64,
    /// PLL phase gain per frame.
    pub pll_phase_gain: f64,
    /// PLL frequency gain per frame: the fraction of the mean phase error per frame turned into a
    /// frequency correction (with the phase gain, a second-order loop of ~10 Hz bandwidth).
    pub pll_freq_gain: f64,
    /// FLL gain per frame on the frequency error seen within the frame.
    pub fll_gain: f64,
    /// Delay search half-width while locked, samples at the capture rate.
    pub window_samples: f64,
    /// Summed pilot SNR (linear) below which a frame has no measurement: 30 (14.8 dB) keeps the
    /// delay's Cramer-Rao sigma under ~1/10 of a sample at any LTE bandwidth.
    pub min_total_snr: f64,
    /// Consecutive frames without a measurement after which lock is declared lost (10 = 100 ms).
    pub loss_frames: u32,
    /// Consecutive frames with a measurement needed to declare lock (again).
    pub lock_frames: u32,
    /// Frames without a measurement, beyond `loss_frames`, after which a PSS search over a whole
    /// half-frame of timings looks for the cell (the widened window had its chance first: 5 = 50 ms).
    pub reacq_after_frames: u32,
    /// Frames between two PSS searches while the cell stays lost (10 = 100 ms: a returning cell is
    /// found within 100 ms plus `lock_frames`).
    pub reacq_interval_frames: u32,
}

impl Default for TrackConfig {
    fn default() -> Self {
        TrackConfig {
            dll_gain: 0.5,
            pll_phase_gain: 0.5,
            pll_freq_gain: 0.1,
            fll_gain: 0.5,
            window_samples: 0.0,
            min_total_snr: 30.0,
            loss_frames: 10,
            lock_frames: 2,
            reacq_after_frames: 5,
            reacq_interval_frames: 10,
        }
    }
}

/// A cell to track: what acquisition found (or what the user gives).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrackCell {
    pub pci: u16,
    pub n_rb: u16,
    pub ports: u8,
    pub cp: CyclicPrefix,
    /// Start of a frame at the capture's rate (fractional sample index).
    pub frame_start_sample: f64,
    /// That frame's SFN.
    pub sfn: u16,
    /// Carrier offset, Hz.
    pub cfo_hz: f64,
}

impl TrackCell {
    /// The tracker's start from what acquisition found; None without a MIB (N_RB and SFN unknown).
    pub fn from_acquired(c: &crate::acquire::CellReport) -> Option<Self> {
        let mib = c.mib.as_ref()?;
        Some(TrackCell {
            pci: c.pci,
            n_rb: mib.n_rb,
            ports: mib.ports,
            cp: c.cp,
            frame_start_sample: c.frame_start_sample,
            sfn: mib.sfn,
            cfo_hz: c.cfo_hz,
        })
    }
}

/// Tracks every acquired cell with a MIB through the whole in-memory capture `x` (sampled at `fs`,
/// centre `fc`, starting at `t0`): the epochs, cell after cell. For short captures (tests, the demo);
/// `cellnav track` streams instead.
pub fn track_in_memory(
    x: &[Complex32],
    fs: f64,
    fc: Option<f64>,
    t0: Timestamp,
    cells: &[crate::acquire::CellReport],
    cfg: &TrackConfig,
) -> Result<Vec<Epoch>> {
    let mut out = Vec::new();
    for tc in cells.iter().filter_map(TrackCell::from_acquired) {
        let mut t = CellTracker::new(cfg, &tc, fs, fc, t0)?;
        while usize::try_from(t.needs().1).unwrap_or(usize::MAX) <= x.len() {
            if let (Some(e), _) = t.process_frame(x, 0) {
                out.push(e);
            }
        }
    }
    Ok(out)
}

/// One tracked frame of one cell: a row of the `track` CSV.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Epoch {
    /// Receive time of the frame's first sample.
    pub t: Timestamp,
    pub pci: u16,
    pub sfn: u16,
    /// The frame's first sample (first arriving path), fractional index at the capture's rate.
    pub frame_start_sample: f64,
    pub pseudorange_m: f64,
    /// Carrier offset being tracked (Doppler plus oscillator error), Hz.
    pub doppler_hz: f64,
    pub cn0_dbhz: f64,
    pub locked: bool,
    /// Cramer-Rao standard deviation of this pseudorange, m.
    pub sigma_m: f64,
    /// Delay of the strongest path minus the first path, m (a multipath indicator).
    pub strongest_minus_first_m: f64,
}

/// Frames after a re-acquisition over which the MIB is tried before the counted SFN is kept
/// (two BCH periods: each frame's PBCH is decoded alone, so a frame lost to noise has 7 more chances).
pub const MIB_REREAD_FRAMES: u32 = 8;
/// The MIB decoder's sample rate (the central 6 RB, TS 36.211 6.6).
const MIB_RATE_HZ: f64 = 1.92e6;

/// Tracker events besides lock changes, polled with [`CellTracker::take_events`] (kept apart from
/// [`LockEvent`] so that its matches elsewhere stay exhaustive).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum TrackEvent {
    /// The MIB read after a re-acquisition gives another SFN than the tracker's frame count; the
    /// MIB's is used from this frame on (a wrong SFN shifts the pseudorange by multiples of 10 ms
    /// and pairs the wrong base epoch).
    SfnMismatch {
        pci: u16,
        frame_start_sample: u64,
        counted: u16,
        decoded: u16,
    },
    /// No MIB decoded within [`MIB_REREAD_FRAMES`] measured frames after a re-acquisition: the
    /// counted SFN is kept, unconfirmed.
    SfnUnconfirmed { pci: u16, frame_start_sample: u64 },
}

/// Lock state changes, carried with the data.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LockEvent {
    Locked { pci: u16, frame_start_sample: u64 },
    Lost { pci: u16, frame_start_sample: u64 },
}

/// The numerology used to track a cell of `n_rb` sampled at `fs`: the FFT spans fs / 15 kHz, which must
/// be a multiple of 128 (fs a multiple of 1.92 MHz) for the CP lengths to be whole samples. A capture
/// narrower than the cell keeps the central resource blocks of the largest standard bandwidth whose
/// standard rate fits in fs (the CRS of the central RBs do not depend on the cell's bandwidth, TS
/// 36.211 6.10.1.2: m' = m + N_RB^max - N_RB).
pub fn capture_numerology(n_rb: u16, cp: CyclicPrefix, fs: f64) -> Result<Numerology> {
    Numerology::new(n_rb, cp)?;
    let n = fs / SUBCARRIER_SPACING_HZ;
    let ni = n.round() as usize;
    if (n - ni as f64).abs() > 1e-6 || !ni.is_multiple_of(128) {
        return Err(Error::invalid(
            "sample rate",
            format!("{fs} Hz: tracking needs a multiple of 1.92 Msps (resample the capture first)"),
        ));
    }
    let fits = STANDARD_N_RB
        .iter()
        .copied()
        .filter(|&r| Numerology::new(r, cp).is_ok_and(|m| m.fft_size <= ni))
        .max()
        .unwrap_or(6);
    Ok(Numerology {
        n_rb: n_rb.min(fits),
        cp,
        fft_size: ni,
    })
}

/// Tracks one cell frame by frame.
#[derive(Debug)]
pub struct CellTracker {
    cfg: TrackConfig,
    cell: TrackCell,
    num: Numerology,
    crs: CrsTable,
    front: Front,
    fs: f64,
    fc: Option<f64>,
    t0: Timestamp,
    /// Predicted start of the next frame (capture samples).
    next_start: f64,
    sfn: u16,
    /// Carrier NCO: frequency (Hz) and phase (rad) at sample 0 of the capture.
    cfo_hz: f64,
    nco_phase0: f64,
    /// Timing rate learnt by the DLL where no carrier frequency is known to aid it (samples/frame).
    rate_samples: f64,
    locked: bool,
    hits: u32,
    misses: u32,
    ever_locked: bool,
    /// The PSS correlator of the cell's N_ID_2, planned at the first search.
    searcher: Option<reacquire::PssSearcher>,
    reacquisitions: u32,
    /// After a loss of lock: the measured frames that have tried to re-read the SFN from the MIB.
    sfn_reread: Option<u32>,
    events: Vec<TrackEvent>,
}

impl CellTracker {
    /// A tracker for `cell` in a capture at `fs` Hz (centre `fc` Hz if known) starting at `t0`.
    pub fn new(
        cfg: &TrackConfig,
        cell: &TrackCell,
        fs: f64,
        fc: Option<f64>,
        t0: Timestamp,
    ) -> Result<Self> {
        let num = capture_numerology(cell.n_rb, cell.cp, fs)?;
        if !(cfg.dll_gain > 0.0 && cfg.dll_gain <= 1.0) {
            return Err(Error::invalid("dll_gain", "must be in (0, 1]"));
        }
        Ok(CellTracker {
            cfg: cfg.clone(),
            crs: CrsTable::new(cell.pci, &num),
            front: Front::new(&num),
            num,
            fs,
            fc: fc.filter(|f| f.is_finite() && *f > 0.0),
            t0,
            next_start: cell.frame_start_sample,
            sfn: cell.sfn % 1024,
            cfo_hz: cell.cfo_hz,
            nco_phase0: 0.0,
            rate_samples: 0.0,
            locked: false,
            hits: 0,
            misses: 0,
            ever_locked: false,
            searcher: None,
            reacquisitions: 0,
            sfn_reread: None,
            events: Vec::new(),
            cell: cell.clone(),
        })
    }

    pub fn pci(&self) -> u16 {
        self.cell.pci
    }

    /// Whether the cell was ever locked (a cell never locked was not found in the capture).
    pub fn ever_locked(&self) -> bool {
        self.ever_locked
    }

    /// How many times a PSS search moved the tracker to a new timing.
    pub fn reacquisitions(&self) -> u32 {
        self.reacquisitions
    }

    /// The events since the last call (SFN re-reads after re-acquisition).
    pub fn take_events(&mut self) -> Vec<TrackEvent> {
        std::mem::take(&mut self.events)
    }

    /// The SFN of the frame whose first sample is `start` (capture samples), from its MIB: the
    /// first subframe and a half cut from `buf`, the carrier removed, resampled to 1.92 Msps and
    /// given to the acquisition's decoder. None if the PBCH does not decode.
    fn read_sfn(&self, buf: &[Complex32], buf_start: u64, start: f64) -> Option<u16> {
        let ratio = self.fs / MIB_RATE_HZ;
        let rel = start - buf_start as f64;
        // Some samples ahead of the frame where the buffer has them: the resampler's circular
        // edges then fall before the PBCH, which sits 0.5 ms into the subframe.
        let i0 = (rel.floor() - 16.0 * ratio).max(0.0) as usize;
        let i1 =
            ((rel + 1.5 * self.num.samples_per_subframe() as f64).ceil() as usize).min(buf.len());
        let mut seg = buf.get(i0..i1)?.to_vec();
        crate::dsp::rotate::rotate_in_place(&mut seg, -self.cfo_hz, self.fs, 0.0);
        let y = crate::dsp::resample::resample_fft(&seg, self.fs, MIB_RATE_HZ).ok()?;
        let at = (rel - i0 as f64) / ratio;
        crate::acquire::mib::decode_mib(&y, self.cell.pci, self.cell.cp, at).map(|m| m.sfn_first)
    }

    /// After a loss of lock, at a measured frame starting at `start`: re-reads the SFN, replacing
    /// the count on a mismatch. False while the SFN is still unconfirmed (the frame's epoch is held
    /// back: its pseudorange could be off by whole frames).
    fn check_sfn(&mut self, buf: &[Complex32], buf_start: u64, start: f64) -> bool {
        let Some(tries) = self.sfn_reread else {
            return true;
        };
        let at = start.max(0.0) as u64;
        match self.read_sfn(buf, buf_start, start) {
            Some(sfn) => {
                if sfn != self.sfn {
                    tracing::warn!(
                        pci = self.cell.pci,
                        counted = self.sfn,
                        decoded = sfn,
                        "SFN after re-acquisition differs from the frame count"
                    );
                    self.events.push(TrackEvent::SfnMismatch {
                        pci: self.cell.pci,
                        frame_start_sample: at,
                        counted: self.sfn,
                        decoded: sfn,
                    });
                    self.sfn = sfn;
                }
                self.sfn_reread = None;
                true
            }
            None if tries + 1 >= MIB_REREAD_FRAMES => {
                self.events.push(TrackEvent::SfnUnconfirmed {
                    pci: self.cell.pci,
                    frame_start_sample: at,
                });
                self.sfn_reread = None;
                true
            }
            None => {
                self.sfn_reread = Some(tries + 1);
                false
            }
        }
    }

    /// Whether this frame, if it has no measurement, is followed by a PSS search.
    fn search_due(&self) -> bool {
        let first = self.cfg.loss_frames + self.cfg.reacq_after_frames;
        // `misses` counts the frames before this one; the search runs when this one misses too.
        let m = self.misses + 1;
        !self.locked
            && m >= first
            && (m - first).is_multiple_of(self.cfg.reacq_interval_frames.max(1))
    }

    /// Samples a PSS search of this frame reads beyond `needs().0`.
    fn search_span(&self) -> usize {
        // Two half-frames of timings plus one symbol (as `PssSearcher::span`).
        self.num.samples_per_frame() + self.num.fft_size
    }

    fn frame_len(&self) -> f64 {
        self.num.samples_per_frame() as f64
    }

    fn window(&self) -> f64 {
        let cp = self.num.cp_len(1) as f64;
        if self.locked {
            if self.cfg.window_samples > 0.0 {
                self.cfg.window_samples
            } else {
                // Half the CP: multipath beyond it is rare, and the DLL keeps the error well inside.
                (cp / 2.0).max(4.0)
            }
        } else {
            cp
        }
    }

    /// The sample range `[a, b)` the next frame needs.
    pub fn needs(&self) -> (u64, u64) {
        let margin = self.window().ceil() + 2.0;
        let a = (self.next_start - margin).floor().max(0.0) as u64;
        let mut b = (self.next_start + self.frame_len() + margin)
            .ceil()
            .max(0.0) as u64;
        if self.search_due() {
            b = b.max(a + self.search_span() as u64);
        }
        (a, b)
    }

    /// Processes the next frame from `buf`, which holds samples `[buf_start, buf_start + len)` and
    /// must cover `needs()`. Returns the frame's epoch (None when the frame has no measurement) and any
    /// lock event. Advances to the next frame in every case.
    pub fn process_frame(
        &mut self,
        buf: &[Complex32],
        buf_start: u64,
    ) -> (Option<Epoch>, Option<LockEvent>) {
        let (a, b) = self.needs();
        let s = self.next_start;
        let frame_len = self.frame_len();
        let mut measured: Option<(f64, paths::DelayEstimate, f64, f64)> = None;
        if a >= buf_start && b <= buf_start + buf.len() as u64 {
            measured = self.measure(buf, buf_start, s);
        }
        let mut event = None;
        let epoch = match measured {
            Some((d, est, fll_hz, phase_err)) => {
                self.misses = 0;
                self.hits += 1;
                if !self.locked && self.hits >= self.cfg.lock_frames {
                    self.locked = true;
                    self.ever_locked = true;
                    event = Some(LockEvent::Locked {
                        pci: self.cell.pci,
                        frame_start_sample: s.max(0.0) as u64,
                    });
                }
                // Carrier loops: FLL on the in-frame frequency error, PLL on the mean phase error.
                let t_frame = frame_len / self.fs;
                let df = self.cfg.fll_gain * fll_hz
                    + self.cfg.pll_freq_gain * phase_err / (2.0 * std::f64::consts::PI * t_frame);
                self.cfo_hz += df;
                // Keep the NCO phase continuous at this frame's start despite the new frequency.
                self.nco_phase0 += self.cfg.pll_phase_gain * phase_err
                    - 2.0 * std::f64::consts::PI * df * s / self.fs;
                let start = s + d;
                let sfn_known = self.check_sfn(buf, buf_start, start);
                let t = time_of_sample(self.t0, start, self.fs);
                let n = self.num.fft_size as f64;
                let var_samples = n * n
                    / (8.0 * std::f64::consts::PI.powi(2) * est.total_snr * est.rms_freq.powi(2))
                        .max(1e-30);
                let per_pilot_snr = est.total_snr / self.pilots_per_frame() as f64;
                let cn0 = per_pilot_snr * self.num.n_sc() as f64 * SUBCARRIER_SPACING_HZ;
                // DLL: move the window towards the first path.
                self.next_start = s + frame_len + self.rate() + self.cfg.dll_gain * d;
                if self.fc.is_none() {
                    self.rate_samples += 0.1 * self.cfg.dll_gain * d;
                }
                sfn_known.then(|| Epoch {
                    t,
                    pci: self.cell.pci,
                    sfn: self.sfn,
                    frame_start_sample: start,
                    pseudorange_m: pseudorange_m(t, self.sfn),
                    doppler_hz: self.cfo_hz,
                    cn0_dbhz: 10.0 * cn0.max(1e-30).log10(),
                    locked: self.locked,
                    sigma_m: var_samples.sqrt() * SPEED_OF_LIGHT_M_S / self.fs,
                    strongest_minus_first_m: (est.strongest - est.first_path) * SPEED_OF_LIGHT_M_S
                        / self.fs,
                })
            }
            None => {
                let search = self.search_due();
                self.hits = 0;
                self.misses += 1;
                if self.locked && self.misses >= self.cfg.loss_frames {
                    self.locked = false;
                    self.sfn_reread = Some(0);
                    event = Some(LockEvent::Lost {
                        pci: self.cell.pci,
                        frame_start_sample: s.max(0.0) as u64,
                    });
                }
                let mut start = s;
                if search && a >= buf_start && b <= buf_start + buf.len() as u64 {
                    if let Some(found) = self.search_pss(buf, buf_start, a) {
                        start = found;
                        self.reacquisitions += 1;
                    }
                }
                self.next_start = start + frame_len + self.rate();
                None
            }
        };
        self.sfn = (self.sfn + 1) % 1024;
        (epoch, event)
    }

    /// Searches the PSS of the cell's N_ID_2 over the half-frame of timings from sample `a` on: the
    /// frame start of this frame that the strongest PSS gives, taken within half a half-frame of the
    /// prediction (a PSS repeats every 5 ms; a cell lost by more than 2.5 ms is not a UAV's drift).
    /// The CRS measurement of the next frames confirms it is this cell (another with the same N_ID_2
    /// fails the CRS and is searched past at the next interval).
    fn search_pss(&mut self, buf: &[Complex32], buf_start: u64, a: u64) -> Option<f64> {
        let off = usize::try_from(a - buf_start).ok()?;
        let x = buf.get(off..off + self.search_span())?;
        let num = &self.num;
        let n_id_2 = (self.cell.pci % 3) as u8;
        let searcher = self
            .searcher
            .get_or_insert_with(|| reacquire::PssSearcher::new(num, n_id_2));
        // The NCO's frequency; its phase does not matter to a power search.
        let hit = searcher.search(x, self.cfo_hz / self.fs)?;
        let l = crate::lte::pss::pss_symbol_in_slot(self.num.cp);
        let frame0 = a as f64 + hit.body_offset - self.num.symbol_body_start(l) as f64;
        let h = self.frame_len() / 2.0;
        let s = self.next_start;
        Some(s + (frame0 - s + h / 2.0).rem_euclid(h) - h / 2.0)
    }

    /// Samples per frame beyond the nominal: the carrier offset compresses or stretches time by
    /// -cfo/fc (a common reference for LO and sample clock, and Doppler alike).
    fn rate(&self) -> f64 {
        match self.fc {
            Some(fc) => -self.cfo_hz / fc * self.frame_len(),
            None => self.rate_samples,
        }
    }

    fn pilots_per_frame(&self) -> usize {
        let ports = if self.cell.ports >= 2 { 2 } else { 1 };
        ports * 2 * crs_symbols_in_slot(0, self.num.cp).len() * 10 * 2 * usize::from(self.num.n_rb)
    }

    /// Demodulates the CRS of every subframe of the frame starting at `s` and estimates the first path
    /// (delay relative to s), the in-frame frequency error and the mean phase error.
    fn measure(
        &mut self,
        buf: &[Complex32],
        buf_start: u64,
        s: f64,
    ) -> Option<(f64, paths::DelayEstimate, f64, f64)> {
        let num = &self.num;
        let per_slot = num.cp.symbols_per_slot();
        let sub_len = num.samples_per_subframe() as f64;
        let n_ports: u8 = if self.cell.ports >= 2 { 2 } else { 1 };
        let n = num.fft_size;
        let w_nco = std::f64::consts::TAU * self.cfo_hz / self.fs;
        let stretch = 1.0 + self.rate() / self.frame_len();
        self.front.start_frame(w_nco);
        for sf in 0..10usize {
            for l_sf in 0..num.symbols_per_subframe() {
                let l = l_sf % per_slot;
                if !crs_symbols_in_slot(0, num.cp).contains(&l) {
                    continue;
                }
                // The frame is stretched by the code Doppler (rate): symbols drift within it.
                let nominal = sf as f64 * sub_len + num.symbol_body_start(l_sf) as f64;
                let body = s + nominal * stretch;
                let bi = body.round();
                if bi < buf_start as f64 {
                    return None;
                }
                let off = (bi - buf_start as f64) as usize;
                let x = buf.get(off..off + n)?;
                // The carrier removed by the NCO (phase continuous over the capture): its phasors
                // over the window from the frame's table, the symbol's start phase on the pilots.
                self.front.demod(x);
                let ph0 = -(self.nco_phase0 + w_nco * bi).rem_euclid(std::f64::consts::TAU);
                let c = num_complex::Complex64::from_polar(1.0, ph0);
                // Demodulated at the whole-sample window; the fraction `frac` (the symbol sits
                // that late in the window) is undone on the pilots only, as a phase per subcarrier.
                let wf = std::f64::consts::TAU * (body - bi) / n as f64;
                for port in 0..n_ports {
                    if let Some(crs) = self.crs.in_subframe(port, sf, l_sf) {
                        self.front
                            .add_pilots(port, crs.offset, crs.values, c, wf, body);
                    }
                }
            }
        }
        let w = self.window();
        let est = self.front.estimate(-w, w, self.cfg.min_total_snr)?;
        // Carrier: the first path's complex amplitude per symbol (port 0 only: port 1 has its own
        // channel phase).
        let amps = self.front.port0_amplitudes(est.first_path);
        let mut r = Complex32::default();
        let mut dt_sum = 0.0;
        for p in amps.windows(2) {
            r += p[1].1 * p[0].1.conj();
            dt_sum += p[1].0 - p[0].0;
        }
        let dt = dt_sum / (amps.len().saturating_sub(1)).max(1) as f64;
        let fll_hz = f64::from(r.arg()) * self.fs / (2.0 * std::f64::consts::PI * dt.max(1.0));
        let mean: Complex32 = amps.iter().map(|p| p.1).sum();
        let phase_err = f64::from(mean.arg());
        Some((est.first_path, est, fll_hz, phase_err))
    }
}
