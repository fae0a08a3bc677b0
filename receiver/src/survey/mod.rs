//! `cellnav survey`: the LTE carriers of a wideband capture, found on the 100 kHz raster, each
//! channelised to 1.92 Msps and acquired, with per-cell EARFCN, band, RSRP/RSRQ/SINR and ppm error.
//!
//! Flow: averaged spectrum -> occupied runs of raster points (`raster`) -> per run, from its middle
//! outwards in 200 kHz steps, channelise (`channelise`) and acquire (the acquisition searches
//! +-100 kHz, so the steps leave no gap) until a carrier is found -> that carrier's bandwidth (from
//! its MIB) is cut from the run and the rest searched again -> each cell measured (`measure`).

pub mod band;
pub mod channelise;
pub mod measure;
pub mod raster;

use crate::acquire::pss_search::SEARCH_RATE_HZ;
use crate::acquire::{acquire, kernels, AcquireConfig, CellReport, CFO_COMMON_TOL_HZ};
use crate::lte::numerology::{CyclicPrefix, STANDARD_N_RB};
use crate::{Complex32, Error, Result};
use band::RASTER_HZ;
use serde::{Deserialize, Serialize};

/// Half-width kept flat by the channeliser, Hz: the central 6 RB (540 kHz) plus the acquisition's
/// default +-100 kHz carrier search (SPEC 3), inside the 1.92 Msps channel's +-960 kHz.
pub const CHANNEL_PASS_HZ: f64 = 640e3;
/// Raster points between the channeliser centres tried inside a run: 200 kHz, twice the raster,
/// because the acquisition's +-100 kHz search covers the points between.
const SCAN_STEP: u32 = 2;
/// A run left over beside a found carrier is searched again only if it spans at least this many
/// raster points: 1.1 MHz, the narrowest carrier's central 6 RB (1.08 MHz); shorter leftovers are
/// the found carrier's own edge as the 1.08 MHz occupancy window smears it.
const MIN_LEFTOVER_POINTS: u32 = 11;
/// Occupied width of a carrier beyond its N_RB x 180 kHz: the DC subcarrier (TS 36.211 6.12).
const DC_SUBCARRIER_HZ: f64 = 15e3;
/// Resource-block width, Hz (12 subcarriers of 15 kHz).
const RB_HZ: f64 = 180e3;
/// How far outside a carrier's band its occupied run starts, Hz: the +-540 kHz occupancy window
/// (`raster`) passes its threshold (1.5 dB) once it overlaps a carrier at ~10 dB per RE by ~4%, about
/// 50 kHz, so a run begins ~490 kHz before the band edge. An error of +-100 kHz is absorbed by the
/// acquisition's search; beyond it the scan finds the centre later.
const EDGE_INSET_HZ: f64 = 490e3;

/// Settings of the survey.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SurveyConfig {
    /// The acquisition run on each channelised carrier (its window bounds the samples read).
    pub acquire: AcquireConfig,
    /// At most this many acquisitions (channeliser centres) per capture: bounds the time spent on a
    /// capture whose occupied runs hold no carrier.
    pub max_acquisitions: usize,
    /// The capture's conversion gain, dB: dBFS minus dBm at the antenna port; RSRP in dBm needs it.
    pub gain_db: Option<f64>,
}

impl Default for SurveyConfig {
    fn default() -> Self {
        SurveyConfig {
            acquire: AcquireConfig {
                max_window_ms: 80.0,
                ..AcquireConfig::default()
            },
            max_acquisitions: 200,
            gain_db: None,
        }
    }
}

/// A wideband capture to survey.
#[derive(Debug, Clone, Copy)]
pub struct Wideband<'a> {
    pub samples: &'a [Complex32],
    /// Samples per second.
    pub sample_rate: f64,
    /// The capture's centre frequency, Hz.
    pub center_frequency_hz: f64,
}

/// One cell found, with its carrier (see docs/acquisition.md "Survey" for the fields).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SurveyCell {
    /// Downlink EARFCN of the carrier (null outside every band of `band::BANDS`).
    pub earfcn: Option<u32>,
    /// E-UTRA band (the lowest-numbered band holding the raster point).
    pub band: Option<u16>,
    /// The carrier's nominal centre: the raster point nearest to the measured frequency, Hz.
    pub frequency_hz: f64,
    /// The carrier as received: capture centre + channel offset + acquired carrier offset, Hz.
    pub measured_frequency_hz: f64,
    pub pci: u16,
    /// From the MIB (null without a CRC-passing MIB).
    pub n_rb: Option<u16>,
    pub ports: Option<u8>,
    pub sfn: Option<u16>,
    pub cp: CyclicPrefix,
    /// RSRP over the central 6 RB, dBFS (full-scale complex sample = 0 dBFS).
    pub rsrp_dbfs: Option<f64>,
    /// RSRP in dBm: rsrp_dbfs - gain_db, when the gain is known.
    pub rsrp_dbm: Option<f64>,
    pub rssi_dbfs: Option<f64>,
    pub rsrq_db: Option<f64>,
    pub sinr_db: Option<f64>,
    /// measured_frequency_hz - frequency_hz: the receiver's frequency error seen on this carrier.
    pub cfo_hz: f64,
    /// cfo_hz / frequency_hz x 1e6.
    pub ppm: f64,
    /// LTE-Cell-Scanner's crystal correction factor: measured / nominal carrier frequency.
    pub correction_factor: f64,
    /// The acquisition's PSS peak-to-floor ratio and per-RE SNR estimate.
    pub psr: f64,
    pub snr_db: f64,
    /// First sample of a subframe 0, at the capture's rate.
    pub frame_start_sample: f64,
}

/// A span of occupied raster points.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OccupiedSpan {
    pub from_hz: f64,
    pub to_hz: f64,
    /// Whether any of its raster points lies in a band of `band::BANDS`.
    pub in_band: bool,
}

/// The survey of one capture.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SurveyReport {
    /// Cells, strongest RSRP first within each carrier, carriers by frequency.
    pub cells: Vec<SurveyCell>,
    /// Distinct carriers found.
    pub carriers: usize,
    /// The occupied spans of the spectrum.
    pub occupied: Vec<OccupiedSpan>,
    /// Raster frequencies (Hz) of found carriers outside every band.
    pub out_of_band_hz: Vec<f64>,
    /// Channeliser centres acquired.
    pub acquisitions: usize,
    /// True if `max_acquisitions` stopped the search before every run was searched.
    pub truncated: bool,
    /// Cells without a MIB dropped because their frequency error disagrees with the MIB-proven
    /// cells' (see `reject_inconsistent`).
    pub rejected: usize,
    pub gain_db: Option<f64>,
}

/// The survey stage.
#[derive(Debug, Clone)]
pub struct Surveyor {
    cfg: SurveyConfig,
}

/// The capture's rate and centre frequency: at least the 1.92 Msps a carrier's search needs, and a
/// centre to place the raster.
fn check_input(w: &Wideband<'_>) -> Result<(f64, f64)> {
    let fs = w.sample_rate;
    let fc = w.center_frequency_hz;
    if !(fs.is_finite() && fs >= SEARCH_RATE_HZ - 1e-6) {
        return Err(Error::invalid(
            "sample rate",
            format!("{fs} Hz is narrower than the 1.92 Msps of an LTE carrier's central 6 RB"),
        ));
    }
    if !(fc.is_finite() && fc > 0.0) {
        return Err(Error::invalid(
            "centre frequency",
            format!("{fc} Hz: a survey needs the capture's centre frequency"),
        ));
    }
    Ok((fs, fc))
}

/// The cells of every carrier, carriers in raster order and each carrier's cells strongest first.
fn by_carrier_and_power(carriers: Vec<(u32, Vec<SurveyCell>)>) -> Vec<SurveyCell> {
    carriers
        .into_iter()
        .flat_map(|(_, mut cells)| {
            cells.sort_by(|a, b| {
                b.rsrp_dbfs
                    .unwrap_or(f64::NEG_INFINITY)
                    .total_cmp(&a.rsrp_dbfs.unwrap_or(f64::NEG_INFINITY))
            });
            cells
        })
        .collect()
}

impl Surveyor {
    pub fn new(cfg: &SurveyConfig) -> Result<Self> {
        if cfg.max_acquisitions == 0 {
            return Err(Error::invalid("max_acquisitions", "must be at least 1"));
        }
        if let Some(g) = cfg.gain_db.filter(|g| !g.is_finite()) {
            return Err(Error::invalid("gain", format!("{g} dB is not a number")));
        }
        if !(cfg.acquire.cfo_max_hz.is_finite()
            && cfg.acquire.cfo_max_hz.abs() + 540e3 <= CHANNEL_PASS_HZ + 1e-6)
        {
            return Err(Error::invalid(
                "carrier search",
                format!(
                    "+-{} Hz exceeds the survey channel's +-100 kHz",
                    cfg.acquire.cfo_max_hz
                ),
            ));
        }
        Ok(Surveyor { cfg: cfg.clone() })
    }

    /// Surveys one capture.
    pub fn process(&mut self, w: Wideband<'_>) -> Result<SurveyReport> {
        let (fs, fc) = check_input(&w)?;
        let max_in = (self.cfg.acquire.max_window_ms * 1e-3 * fs) as usize;
        let x = &w.samples[..w.samples.len().min(max_in.max(1))];
        let spec = raster::Spectrum::estimate(x, fs).ok_or_else(|| {
            Error::invalid(
                "capture",
                format!("{} samples are too few for a spectrum", x.len()),
            )
        })?;
        let runs = raster::occupied_runs(&spec, fc);
        let occupied = runs
            .iter()
            .map(|r| OccupiedSpan {
                from_hz: f64::from(r.first) * RASTER_HZ,
                to_hz: f64::from(r.last) * RASTER_HZ,
                in_band: (r.first..=r.last).any(|p| band::earfcn_of(p).is_some()),
            })
            .collect();
        // Widest first: a carrier's central 6 RB always carry signals, so its centre lies in the
        // widest run of its band, and each carrier found is cut from every run still queued.
        let mut queue: Vec<raster::Run> = runs;
        queue.sort_by_key(|r| std::cmp::Reverse(r.last - r.first));
        // Recorders are usually tuned to a carrier (LTE-Cell-Scanner's files are): the capture's
        // own centre goes first when it is occupied, and a wide carrier found there clears the rest.
        let centre = band::nearest_raster(fc);
        let mut first_centre =
            centre.filter(|c| queue.iter().any(|r| (r.first..=r.last).contains(c)));
        let mut carriers: Vec<(u32, Vec<SurveyCell>)> = Vec::new();
        let mut acquisitions = 0;
        let mut truncated = false;
        'runs: while !queue.is_empty() {
            let run = match first_centre.take() {
                Some(c) => {
                    let i = queue
                        .iter()
                        .position(|r| (r.first..=r.last).contains(&c))
                        .unwrap_or(0);
                    let r = queue.remove(i);
                    (r, Some(c))
                }
                None => (queue.remove(0), None),
            };
            let (run, start) = run;
            for cand in scan_order(run, start) {
                if acquisitions >= self.cfg.max_acquisitions {
                    truncated = true;
                    break 'runs;
                }
                acquisitions += 1;
                let cand_hz = f64::from(cand) * RASTER_HZ;
                let y = channelise::channelise(x, fs, cand_hz - fc, CHANNEL_PASS_HZ)?;
                let cells = acquire(&y, SEARCH_RATE_HZ, &self.cfg.acquire)?;
                let Some(strongest) = cells.first() else {
                    continue;
                };
                let measured = cand_hz + strongest.cfo_hz;
                let Some(point) = band::nearest_raster(measured) else {
                    continue;
                };
                let n_rb = cells
                    .iter()
                    .filter_map(|c| c.mib.as_ref().map(|m| m.n_rb))
                    .max()
                    .unwrap_or(6);
                tracing::debug!(cand, point, n_rb, cells = cells.len(), "carrier");
                if !carriers.iter().any(|(p, _)| *p == point) {
                    let found = cells
                        .iter()
                        .map(|c| self.cell(&y, cand_hz, point, fs, c))
                        .collect();
                    carriers.push((point, found));
                }
                let (lo, hi) = occupied_points(point, n_rb);
                queue = std::iter::once(run)
                    .chain(queue)
                    .flat_map(|r| cut(r, lo, hi))
                    .collect();
                queue.sort_by_key(|r| std::cmp::Reverse(r.last - r.first));
                continue 'runs;
            }
        }
        let rejected = reject_inconsistent(&mut carriers);
        carriers.sort_by_key(|(p, _)| *p);
        let out_of_band_hz = carriers
            .iter()
            .filter(|(p, _)| band::earfcn_of(*p).is_none())
            .map(|(p, _)| f64::from(*p) * RASTER_HZ)
            .collect();
        let n_carriers = carriers.len();
        let cells = by_carrier_and_power(carriers);
        Ok(SurveyReport {
            cells,
            carriers: n_carriers,
            occupied,
            out_of_band_hz,
            acquisitions,
            truncated,
            rejected,
            gain_db: self.cfg.gain_db,
        })
    }

    /// The survey's report of cell `c`, acquired in `y` (the channel centred at `cand_hz`) on the
    /// carrier whose raster point is `point`.
    fn cell(
        &self,
        y: &[Complex32],
        cand_hz: f64,
        point: u32,
        fs: f64,
        c: &CellReport,
    ) -> SurveyCell {
        let nominal = f64::from(point) * RASTER_HZ;
        let measured = cand_hz + c.cfo_hz;
        let cfo = measured - nominal;
        let turned = kernels::rotated(y, -c.cfo_hz, SEARCH_RATE_HZ, 0.0);
        let m = measure::measure(&turned, c.pci, c.cp, c.frame_start_sample);
        let (band, earfcn) =
            band::earfcn_of(point).map_or((None, None), |(b, n)| (Some(b), Some(n)));
        let rsrp = m.map(|m| m.rsrp_dbfs);
        SurveyCell {
            earfcn,
            band,
            frequency_hz: nominal,
            measured_frequency_hz: measured,
            pci: c.pci,
            n_rb: c.mib.as_ref().map(|m| m.n_rb),
            ports: c.mib.as_ref().map(|m| m.ports),
            sfn: c.sfn,
            cp: c.cp,
            rsrp_dbfs: rsrp,
            rsrp_dbm: rsrp.zip(self.cfg.gain_db).map(|(p, g)| p - g),
            rssi_dbfs: m.map(|m| m.rssi_dbfs),
            rsrq_db: m.map(|m| m.rsrq_db),
            sinr_db: m.map(|m| m.sinr_db),
            cfo_hz: cfo,
            ppm: cfo / nominal * 1e6,
            correction_factor: measured / nominal,
            psr: c.psr,
            snr_db: c.snr_db,
            frame_start_sample: c.frame_start_sample * fs / SEARCH_RATE_HZ,
        }
    }
}

/// The raster points (first, last) that a carrier of `n_rb` centred at `point` occupies.
fn occupied_points(point: u32, n_rb: u16) -> (u32, u32) {
    let half_hz = 0.5 * (f64::from(n_rb) * RB_HZ + DC_SUBCARRIER_HZ);
    let half = (half_hz / RASTER_HZ).ceil() as u32;
    (point.saturating_sub(half), point + half)
}

/// `r` without the points lo..=hi: the pieces left of at least MIN_LEFTOVER_POINTS, or `r` itself
/// if it does not meet them.
fn cut(r: raster::Run, lo: u32, hi: u32) -> Vec<raster::Run> {
    if r.last < lo || r.first > hi {
        return vec![r];
    }
    let mut out = Vec::new();
    if r.first + MIN_LEFTOVER_POINTS <= lo {
        out.push(raster::Run {
            first: r.first,
            last: lo - 1,
        });
    }
    if hi + MIN_LEFTOVER_POINTS <= r.last {
        out.push(raster::Run {
            first: hi + 1,
            last: r.last,
        });
    }
    out
}

/// Drops the cells without a CRC-passing MIB whose carrier offset disagrees with the receiver's
/// frequency error that the MIB-proven cells show, and the carriers left empty; returns how many
/// cells went. All carriers of one capture are seen through one oscillator, so their offsets scale
/// with frequency by one ppm figure; a cell off that line by more than the acquisition's
/// CFO_COMMON_TOL_HZ (eNodeB error and Doppler) is a PSS-like pattern in another carrier's data
/// (measured on the HackRF capture: two such cells inside its 20 MHz carrier, 26 and 9 kHz off).
fn reject_inconsistent(carriers: &mut Vec<(u32, Vec<SurveyCell>)>) -> usize {
    let mut proven: Vec<f64> = carriers
        .iter()
        .flat_map(|(_, cells)| cells.iter())
        .filter(|c| c.n_rb.is_some())
        .map(|c| c.ppm)
        .collect();
    if proven.is_empty() {
        return 0;
    }
    proven.sort_by(f64::total_cmp);
    let ppm = proven[proven.len() / 2];
    let mut rejected = 0;
    for (_, cells) in carriers.iter_mut() {
        let before = cells.len();
        cells.retain(|c| {
            let keep = c.n_rb.is_some()
                || (c.cfo_hz - ppm * 1e-6 * c.frequency_hz).abs() <= CFO_COMMON_TOL_HZ;
            if !keep {
                tracing::debug!(
                    pci = c.pci,
                    freq = c.frequency_hz,
                    cfo = c.cfo_hz,
                    ppm,
                    "rejected: frequency error unlike the proven cells'"
                );
            }
            keep
        });
        rejected += before - cells.len();
    }
    carriers.retain(|(_, cells)| !cells.is_empty());
    rejected
}

/// The channeliser centres tried in `run`, each once: `start` (the capture's centre, if given and
/// inside), the run's middle (an isolated carrier's centre), the edge-fitted centres (for each
/// standard bandwidth, the centre of a carrier whose band begins at the run's first point or ends
/// at its last: carriers packed side by side make one run), then every SCAN_STEP points from the
/// middle outwards.
fn scan_order(run: raster::Run, start: Option<u32>) -> Vec<u32> {
    let mid = run.first + (run.last - run.first) / 2;
    let inside = |p: u32| (run.first..=run.last).contains(&p);
    let mut out: Vec<u32> = start.filter(|&s| inside(s)).into_iter().collect();
    out.push(mid);
    for n_rb in STANDARD_N_RB {
        let half_hz = 0.5 * (f64::from(n_rb) * RB_HZ + DC_SUBCARRIER_HZ);
        let d = ((EDGE_INSET_HZ + half_hz) / RASTER_HZ).round() as u32;
        out.push(run.first + d);
        if let Some(p) = run.last.checked_sub(d) {
            out.push(p);
        }
    }
    let mut d = SCAN_STEP;
    while mid + d <= run.last || mid >= run.first + d {
        out.push(mid + d);
        if let Some(p) = mid.checked_sub(d) {
            out.push(p);
        }
        d += SCAN_STEP;
    }
    let mut seen = std::collections::HashSet::new();
    out.retain(|&p| inside(p) && seen.insert(p));
    out
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn scan_order_covers_the_run_from_its_middle() {
        // A run of 1.1 MHz: only the 6 PRB edge fits (10 points in from either end).
        let run = raster::Run {
            first: 100,
            last: 110,
        };
        assert_eq!(
            scan_order(run, None),
            vec![105, 110, 100, 107, 103, 109, 101]
        );
        assert_eq!(scan_order(run, Some(109))[..2], [109, 105]);
        let one = raster::Run { first: 7, last: 7 };
        assert_eq!(scan_order(one, None), vec![7]);
        // Every point of a wide run is within 100 kHz of one tried, each tried once.
        let wide = raster::Run {
            first: 18098,
            last: 18202,
        };
        let order = scan_order(wide, Some(18153));
        let mut sorted = order.clone();
        sorted.sort_unstable();
        sorted.dedup();
        assert_eq!(sorted.len(), order.len());
        assert!((wide.first..=wide.last).all(|p| order.iter().any(|&q| p.abs_diff(q) <= 1)));
        // The 25 PRB centre 27 points in from either end comes before the scan reaches it.
        let at = |p: u32| order.iter().position(|&q| q == p).unwrap();
        assert!(at(18125) < 10 && at(18175) < 10, "{order:?}");
    }
}
