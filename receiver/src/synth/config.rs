//! What the user asks `cellnav synth` for (a JSON config file or CLI flags), and its validation: every
//! impossible value is rejected once, here, with a message naming the field.

use crate::lte::numerology::{CyclicPrefix, STANDARD_N_RB, SUBCARRIER_SPACING_HZ};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};

/// Largest PCI (TS 36.211 6.11: 3 * 167 + 2).
pub const MAX_PCI: u16 = 503;
/// Capture FFT sizes must be multiples of the smallest LTE FFT (128 at 1.92 Msps) so that every CP
/// length (160 and 144 Ts, TS 36.211 table 6.12-1) is a whole number of samples.
pub const FFT_SIZE_QUANTUM: usize = 128;
/// Largest capture FFT accepted: 4096, i.e. 61.44 Msps (twice the 20 MHz rate).
pub const MAX_FFT_SIZE: usize = 4096;
/// Longest tap delay accepted, ns: 100 us is 30 km of excess path, beyond any urban echo.
pub const MAX_TAP_DELAY_NS: f64 = 100_000.0;
/// Largest |Doppler| accepted, Hz: 2 kHz is 300 m/s at 2 GHz, beyond any UAV.
pub const MAX_DOPPLER_HZ: f64 = 2_000.0;
/// Relative powers accepted, dB: beyond +-60 dB a cell is either alone or invisible in 16-bit samples.
pub const MAX_ABS_POWER_DB: f64 = 60.0;
/// Per-RE SNRs accepted, dB.
pub const SNR_RANGE_DB: (f64, f64) = (-40.0, 100.0);
/// Longest capture accepted, ms (one hour; long captures stream in constant memory anyway).
pub const MAX_DURATION_MS: f64 = 3_600_000.0;

/// Sample format of the written capture.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum OutputDatatype {
    /// Interleaved little-endian int16 I/Q (SigMF ci16_le).
    #[default]
    Ci16,
    /// Interleaved little-endian float32 I/Q (SigMF cf32_le).
    Cf32,
}

/// One multipath tap of a cell, relative to its bulk (line-of-sight) path.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TapSpec {
    /// Excess delay over the bulk path, ns (>= 0).
    pub delay_ns: f64,
    /// Power gain relative to the bulk path, dB.
    pub gain_db: f64,
    /// Phase relative to the bulk path, degrees.
    #[serde(default)]
    pub phase_deg: f64,
}

/// One cell of the capture.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CellSpec {
    /// Physical cell identity 0..=503.
    pub pci: u16,
    /// Downlink resource blocks (6, 15, 25, 50, 75, 100).
    #[serde(default = "default_n_rb")]
    pub n_rb: u16,
    /// Antenna ports (1, 2 or 4).
    #[serde(default = "default_ports")]
    pub ports: u8,
    /// Power relative to the reference cell, dB.
    #[serde(default)]
    pub power_db: f64,
    /// Bulk delay at the capture's start, samples at the capture rate (fractional allowed).
    #[serde(default)]
    pub delay: f64,
    /// Carrier frequency offset seen by the receiver, Hz.
    #[serde(default)]
    pub cfo: f64,
    /// SFN of the frame whose subframe 0 is sent `start_offset` samples before the capture's start.
    #[serde(default)]
    pub sfn: u16,
    /// Doppler, Hz: adds to the carrier rotation and drifts every path's delay at -doppler/f_c.
    #[serde(default)]
    pub doppler: f64,
    /// Cyclic prefix.
    #[serde(default = "default_cp")]
    pub cp: CyclicPrefix,
    /// Complex weight [re, im] per port before the ports are summed (default 1 for every port).
    #[serde(default)]
    pub port_weights: Option<Vec<[f32; 2]>>,
    /// Multipath taps.
    #[serde(default)]
    pub taps: Vec<TapSpec>,
}

fn default_n_rb() -> u16 {
    6
}
fn default_ports() -> u8 {
    1
}
fn default_cp() -> CyclicPrefix {
    CyclicPrefix::Normal
}

/// The whole request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SynthConfig {
    /// Capture sample rate, Hz (a multiple of 1.92 MHz); default: the widest cell's standard rate.
    #[serde(default)]
    pub sample_rate: Option<f64>,
    /// Capture length, ms.
    pub duration_ms: f64,
    /// Per-RE SNR of the strongest cell, dB (None: no noise).
    #[serde(default)]
    pub snr_db: Option<f64>,
    /// Seed of every random choice (grid filler, noise).
    #[serde(default)]
    pub seed: u64,
    /// RF centre frequency, Hz (SigMF core:frequency; needed for Doppler and carrier phase).
    #[serde(default)]
    pub center_frequency: Option<f64>,
    /// Capture start time, RFC 3339 (SigMF core:datetime).
    #[serde(default)]
    pub datetime: Option<String>,
    /// Samples at the capture rate from the start of each cell's frame `sfn` to the capture's start.
    #[serde(default)]
    pub start_offset: u64,
    /// Sample format of the capture.
    #[serde(default)]
    pub datatype: OutputDatatype,
    /// Give each path the RF carrier phase of its delay, exp(-j 2 pi f_c tau) (needs center_frequency).
    #[serde(default)]
    pub carrier_phase: bool,
    /// The cells.
    pub cells: Vec<CellSpec>,
}

/// Validated capture geometry derived from a config.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geometry {
    /// Capture sample rate, Hz.
    pub sample_rate: f64,
    /// Capture FFT size (sample_rate / 15 kHz).
    pub fft_size: usize,
    /// Total samples.
    pub samples: u64,
}

fn finite(what: &str, v: f64) -> Result<f64> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(Error::invalid(what, format!("{v} is not a finite number")))
    }
}

/// The capture FFT size of a sample rate: fs / 15 kHz, which must be a multiple of 128 up to 4096.
pub fn capture_fft_size(sample_rate: f64) -> Result<usize> {
    finite("sample rate", sample_rate)?;
    let n = sample_rate / SUBCARRIER_SPACING_HZ;
    let ni = n.round();
    if sample_rate <= 0.0
        || (n - ni).abs() > 1e-9
        || !(ni as usize).is_multiple_of(FFT_SIZE_QUANTUM)
        || ni as usize > MAX_FFT_SIZE
    {
        return Err(Error::invalid(
            "sample rate",
            format!(
                "{sample_rate} Hz is not a multiple of 1.92 MHz up to 61.44 MHz (the synthesiser needs \
                 an FFT of a multiple of 128 points at 15 kHz; resample afterwards for other rates)"
            ),
        ));
    }
    Ok(ni as usize)
}

impl SynthConfig {
    /// Checks every field; returns the capture geometry.
    pub fn validate(&self) -> Result<Geometry> {
        if self.cells.is_empty() {
            return Err(Error::invalid("cells", "at least one cell is required"));
        }
        let dur = finite("duration", self.duration_ms)?;
        if dur <= 0.0 || dur > MAX_DURATION_MS {
            return Err(Error::invalid(
                "duration",
                format!("{dur} ms is outside (0, {MAX_DURATION_MS}] ms"),
            ));
        }
        if let Some(s) = self.snr_db {
            let s = finite("snr", s)?;
            if !(SNR_RANGE_DB.0..=SNR_RANGE_DB.1).contains(&s) {
                return Err(Error::invalid(
                    "snr",
                    format!(
                        "{s} dB is outside [{}, {}] dB",
                        SNR_RANGE_DB.0, SNR_RANGE_DB.1
                    ),
                ));
            }
        }
        if let Some(f) = self.center_frequency {
            if !f.is_finite() || f <= 0.0 {
                return Err(Error::invalid(
                    "frequency",
                    format!("{f} Hz must be positive"),
                ));
            }
        }
        if let Some(d) = &self.datetime {
            if crate::time::Timestamp::parse_rfc3339(d).is_none() {
                return Err(Error::invalid(
                    "datetime",
                    format!("'{d}' is not an RFC 3339 time such as 2026-12-01T12:00:00Z"),
                ));
            }
        }
        if self.carrier_phase && self.center_frequency.is_none() {
            return Err(Error::invalid(
                "carrier phase",
                "needs the centre frequency (--freq)",
            ));
        }
        let mut seen = Vec::new();
        for c in &self.cells {
            c.validate(self.center_frequency)?;
            if seen.contains(&c.pci) {
                return Err(Error::invalid(
                    "cell",
                    format!("PCI {} is given twice", c.pci),
                ));
            }
            seen.push(c.pci);
        }
        let widest = self.cells.iter().map(|c| c.n_rb).max().unwrap_or(6);
        let sample_rate = match self.sample_rate {
            Some(r) => r,
            // Numerology::new accepts every n_rb validated above.
            None => crate::lte::Numerology::new(widest, CyclicPrefix::Normal)?.sample_rate_hz(),
        };
        let fft_size = capture_fft_size(sample_rate)?;
        for c in &self.cells {
            let std = crate::lte::Numerology::new(c.n_rb, c.cp)?;
            if std.fft_size > fft_size {
                return Err(Error::invalid(
                    "sample rate",
                    format!(
                        "{sample_rate} Hz cannot hold cell {} of {} PRB (needs >= {} Hz)",
                        c.pci,
                        c.n_rb,
                        std.sample_rate_hz()
                    ),
                ));
            }
            if c.cfo.abs() >= sample_rate / 2.0 {
                return Err(Error::invalid(
                    "cfo",
                    format!(
                        "cell {}: {} Hz is beyond the Nyquist limit of {sample_rate} Hz",
                        c.pci, c.cfo
                    ),
                ));
            }
        }
        let samples = (dur * 1e-3 * sample_rate).round() as u64;
        if samples == 0 {
            return Err(Error::invalid(
                "duration",
                format!("{dur} ms is less than one sample"),
            ));
        }
        Ok(Geometry {
            sample_rate,
            fft_size,
            samples,
        })
    }
}

impl CellSpec {
    /// A cell with default parameters (1 port, 0 dB, no delay, no offset, SFN 0).
    pub fn new(pci: u16, n_rb: u16) -> Self {
        CellSpec {
            pci,
            n_rb,
            ports: 1,
            power_db: 0.0,
            delay: 0.0,
            cfo: 0.0,
            sfn: 0,
            doppler: 0.0,
            cp: CyclicPrefix::Normal,
            port_weights: None,
            taps: Vec::new(),
        }
    }

    fn validate(&self, center_frequency: Option<f64>) -> Result<()> {
        let who = |f: &str| format!("cell {} {f}", self.pci);
        if self.pci > MAX_PCI {
            return Err(Error::invalid(
                "cell pci",
                format!("{} is above {MAX_PCI}", self.pci),
            ));
        }
        if !STANDARD_N_RB.contains(&self.n_rb) {
            return Err(Error::invalid(
                who("n_rb"),
                format!("{} is not 6, 15, 25, 50, 75 or 100", self.n_rb),
            ));
        }
        if ![1, 2, 4].contains(&self.ports) {
            return Err(Error::invalid(
                who("ports"),
                format!("{} is not 1, 2 or 4", self.ports),
            ));
        }
        let p = finite(&who("power_db"), self.power_db)?;
        if p.abs() > MAX_ABS_POWER_DB {
            return Err(Error::invalid(
                who("power_db"),
                format!("{p} dB is beyond +-{MAX_ABS_POWER_DB} dB"),
            ));
        }
        let d = finite(&who("delay"), self.delay)?;
        if d < 0.0 {
            return Err(Error::invalid(
                who("delay"),
                format!("{d} samples is negative"),
            ));
        }
        finite(&who("cfo"), self.cfo)?;
        if self.sfn > 1023 {
            return Err(Error::invalid(
                who("sfn"),
                format!("{} is above 1023", self.sfn),
            ));
        }
        let dop = finite(&who("doppler"), self.doppler)?;
        if dop.abs() > MAX_DOPPLER_HZ {
            return Err(Error::invalid(
                who("doppler"),
                format!("{dop} Hz is beyond +-{MAX_DOPPLER_HZ} Hz"),
            ));
        }
        if dop != 0.0 && center_frequency.is_none() {
            return Err(Error::invalid(
                who("doppler"),
                "needs the centre frequency (--freq) to derive the code Doppler",
            ));
        }
        if let Some(w) = &self.port_weights {
            if w.len() != usize::from(self.ports) {
                return Err(Error::invalid(
                    who("port_weights"),
                    format!("{} weights for {} ports", w.len(), self.ports),
                ));
            }
            if w.iter().flatten().any(|x| !x.is_finite()) {
                return Err(Error::invalid(who("port_weights"), "not finite"));
            }
        }
        for t in &self.taps {
            let td = finite(&who("tap delay_ns"), t.delay_ns)?;
            if !(0.0..=MAX_TAP_DELAY_NS).contains(&td) {
                return Err(Error::invalid(
                    who("tap delay_ns"),
                    format!("{td} ns is outside [0, {MAX_TAP_DELAY_NS}] ns"),
                ));
            }
            let g = finite(&who("tap gain_db"), t.gain_db)?;
            if g.abs() > MAX_ABS_POWER_DB {
                return Err(Error::invalid(
                    who("tap gain_db"),
                    format!("{g} dB is beyond +-{MAX_ABS_POWER_DB} dB"),
                ));
            }
            finite(&who("tap phase_deg"), t.phase_deg)?;
        }
        Ok(())
    }

    /// Parses the CLI form `pci=17,n_rb=25,ports=2,power_db=0,delay=0.0,cfo=1500,sfn=0,doppler=0`
    /// (pci required, the rest optional; `cp=extended` also accepted).
    pub fn parse_kv(s: &str) -> Result<Self> {
        let what = "--cell";
        let mut pci = None;
        let mut c = CellSpec::new(0, 6);
        for (k, v) in kv_pairs(what, s)? {
            match k {
                "pci" => pci = Some(parse_num(what, k, v)?),
                "n_rb" => c.n_rb = parse_num(what, k, v)?,
                "ports" => c.ports = parse_num(what, k, v)?,
                "power_db" => c.power_db = parse_num(what, k, v)?,
                "delay" => c.delay = parse_num(what, k, v)?,
                "cfo" => c.cfo = parse_num(what, k, v)?,
                "sfn" => c.sfn = parse_num(what, k, v)?,
                "doppler" => c.doppler = parse_num(what, k, v)?,
                "cp" => {
                    c.cp = match v {
                        "normal" => CyclicPrefix::Normal,
                        "extended" => CyclicPrefix::Extended,
                        _ => return Err(Error::invalid(what, format!("cp '{v}' is not normal or extended"))),
                    }
                }
                _ => {
                    return Err(Error::invalid(
                        what,
                        format!("unknown key '{k}' in '{s}' (pci, n_rb, ports, power_db, delay, cfo, sfn, doppler, cp)"),
                    ))
                }
            }
        }
        c.pci = pci.ok_or_else(|| Error::invalid(what, format!("'{s}' has no pci=")))?;
        Ok(c)
    }
}

/// Parses the CLI form `cell=17,delay_ns=300,gain_db=-6,phase_deg=90` into (pci, tap).
pub fn parse_tap_kv(s: &str) -> Result<(u16, TapSpec)> {
    let what = "--tap";
    let (mut cell, mut delay, mut gain) = (None, None, None);
    let mut phase = 0.0;
    for (k, v) in kv_pairs(what, s)? {
        match k {
            "cell" => cell = Some(parse_num(what, k, v)?),
            "delay_ns" => delay = Some(parse_num(what, k, v)?),
            "gain_db" => gain = Some(parse_num(what, k, v)?),
            "phase_deg" => phase = parse_num(what, k, v)?,
            _ => {
                return Err(Error::invalid(
                    what,
                    format!("unknown key '{k}' in '{s}' (cell, delay_ns, gain_db, phase_deg)"),
                ))
            }
        }
    }
    let cell = cell.ok_or_else(|| Error::invalid(what, format!("'{s}' has no cell=PCI")))?;
    let delay_ns = delay.ok_or_else(|| Error::invalid(what, format!("'{s}' has no delay_ns=")))?;
    let gain_db = gain.ok_or_else(|| Error::invalid(what, format!("'{s}' has no gain_db=")))?;
    Ok((
        cell,
        TapSpec {
            delay_ns,
            gain_db,
            phase_deg: phase,
        },
    ))
}

fn kv_pairs<'a>(what: &str, s: &'a str) -> Result<Vec<(&'a str, &'a str)>> {
    s.split(',')
        .filter(|p| !p.trim().is_empty())
        .map(|p| {
            p.split_once('=')
                .map(|(k, v)| (k.trim(), v.trim()))
                .ok_or_else(|| Error::invalid(what, format!("'{p}' in '{s}' is not key=value")))
        })
        .collect()
}

fn parse_num<T: std::str::FromStr>(what: &str, k: &str, v: &str) -> Result<T> {
    v.parse()
        .map_err(|_| Error::invalid(what, format!("{k}={v}: not a valid number")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_cell_and_tap_flags() {
        let c = CellSpec::parse_kv(
            "pci=17,n_rb=25,ports=2,power_db=-3,delay=0.25,cfo=1500,sfn=7,doppler=0",
        )
        .expect("parses");
        assert_eq!((c.pci, c.n_rb, c.ports, c.sfn), (17, 25, 2, 7));
        assert_eq!((c.power_db, c.delay, c.cfo), (-3.0, 0.25, 1500.0));
        let (pci, t) =
            parse_tap_kv("cell=17,delay_ns=300,gain_db=-6,phase_deg=90").expect("parses");
        assert_eq!(pci, 17);
        assert_eq!((t.delay_ns, t.gain_db, t.phase_deg), (300.0, -6.0, 90.0));
    }

    #[test]
    fn rejects_impossible_values() {
        assert!(CellSpec::parse_kv("n_rb=25").is_err());
        assert!(CellSpec::parse_kv("pci=1,colour=red").is_err());
        assert!(CellSpec::parse_kv("pci=1,cfo=abc").is_err());
        let base = SynthConfig {
            sample_rate: None,
            duration_ms: 10.0,
            snr_db: None,
            seed: 0,
            center_frequency: None,
            datetime: None,
            start_offset: 0,
            datatype: OutputDatatype::Ci16,
            carrier_phase: false,
            cells: vec![CellSpec::new(1, 6)],
        };
        assert!(base.validate().is_ok());
        let bad = |f: &dyn Fn(&mut SynthConfig)| {
            let mut c = base.clone();
            f(&mut c);
            c.validate().is_err()
        };
        assert!(bad(&|c| c.cells[0].pci = 504));
        assert!(bad(&|c| c.cells[0].n_rb = 7));
        assert!(bad(&|c| c.cells[0].ports = 3));
        assert!(bad(&|c| c.cells[0].delay = f64::NAN));
        assert!(bad(&|c| c.cells[0].doppler = 100.0)); // no centre frequency
        assert!(bad(&|c| c.duration_ms = 0.0));
        assert!(bad(&|c| c.sample_rate = Some(2.4e6)));
        assert!(!bad(&|c| c.sample_rate = Some(19.2e6)));
        assert!(bad(&|c| c.sample_rate = Some(1.92e6 * 3.0 + 1.0)));
        assert!(bad(&|c| {
            c.cells[0].n_rb = 25;
            c.sample_rate = Some(1.92e6);
        }));
        assert!(bad(&|c| c.cells.push(CellSpec::new(1, 6))));
        assert!(bad(&|c| c.datetime = Some("yesterday".into())));
        assert!(!bad(&|c| c.sample_rate = Some(5.76e6)));
    }
}
