//! One-shot captures from a USRP at a list of frequencies (cargo feature `uhd`), for
//! `cellnav survey uhd:ARGS --earfcn LIST`: tune, take a fixed number of samples, tune again.
//!
//! Unlike [`super::uhd::UhdSource`], which streams for the whole process, the sweep opens a
//! streamer per capture with UHD's "count and done" mode and drops it before retuning, so one device
//! handle serves every frequency.

use crate::{Complex32, Error, Result};
use num_complex::Complex;

/// Scale of sc16 samples to full scale 1.0 (as `iq::decode`: 2^15).
const SC16_FULL_SCALE: f32 = 32768.0;
/// Samples discarded after each retune, s: the LO and the front end's DC and gain loops settle in a
/// few milliseconds on B2xx/N2xx (Ettus application notes); 10 ms is two half-frames of margin.
const SETTLE_S: f64 = 0.010;
/// Receive call timeout, s, and how many may pass without a sample before the capture is abandoned.
const RECV_TIMEOUT_S: f64 = 0.5;
const MAX_TIMEOUTS: u32 = 4;

/// An open USRP for sweeps.
pub struct UhdSweep {
    usrp: uhd::Usrp,
    name: String,
    rate: f64,
}

impl std::fmt::Debug for UhdSweep {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("UhdSweep")
            .field("name", &self.name)
            .field("rate", &self.rate)
            .finish()
    }
}

fn uhd_err(what: &str, e: impl std::fmt::Display) -> Error {
    Error::invalid(format!("USRP {what}"), e.to_string())
}

/// One capture: its samples and the rate and centre frequency the device actually used.
#[derive(Debug, Clone)]
pub struct SweepCapture {
    pub samples: Vec<Complex32>,
    pub sample_rate: f64,
    pub center_frequency_hz: f64,
}

impl UhdSweep {
    /// Opens the device (`args` as UHD takes them; empty: the first found) at `rate`, with `gain` dB
    /// and `antenna` if given.
    pub fn open(args: &str, rate: f64, gain: Option<f64>, antenna: Option<&str>) -> Result<Self> {
        let name = format!("uhd:{args}");
        let mut usrp = uhd::Usrp::open(args).map_err(|e| uhd_err(&name, e))?;
        usrp.set_rx_sample_rate(rate, 0)
            .map_err(|e| uhd_err("sample rate", e))?;
        if let Some(g) = gain {
            usrp.set_rx_gain(g, 0, "").map_err(|e| uhd_err("gain", e))?;
        }
        if let Some(a) = antenna {
            usrp.set_rx_antenna(a, 0)
                .map_err(|e| uhd_err("antenna", e))?;
        }
        let rate = usrp
            .get_rx_sample_rate(0)
            .map_err(|e| uhd_err("sample rate", e))?;
        Ok(UhdSweep { usrp, name, rate })
    }

    /// Tunes to `freq_hz` and returns the next `n` samples after the settling time.
    pub fn capture(&mut self, freq_hz: f64, n: usize) -> Result<SweepCapture> {
        self.usrp
            .set_rx_frequency(&uhd::TuneRequest::with_frequency(freq_hz), 0)
            .map_err(|e| uhd_err("frequency", e))?;
        let freq = self
            .usrp
            .get_rx_frequency(0)
            .map_err(|e| uhd_err("frequency", e))?;
        let settle = (SETTLE_S * self.rate).ceil() as usize;
        let total = settle + n;
        let mut rx = self
            .usrp
            .get_rx_stream(&uhd::StreamArgs::<Complex<i16>>::new("sc16"))
            .map_err(|e| uhd_err("stream", e))?;
        rx.send_command(&uhd::StreamCommand {
            command_type: uhd::StreamCommandType::CountAndDone(total as u64),
            time: uhd::StreamTime::Now,
        })
        .map_err(|e| uhd_err("start", e))?;
        let mut raw = vec![Complex::new(0i16, 0i16); total];
        let mut got = 0usize;
        let mut timeouts = 0u32;
        while got < total {
            let md = rx
                .receive(&mut [&mut raw[got..]], RECV_TIMEOUT_S, false)
                .map_err(|e| uhd_err("receive", e))?;
            if let Some(err) = md.last_error() {
                match err.kind() {
                    uhd::ReceiveErrorKind::Timeout => {
                        timeouts += 1;
                        if timeouts >= MAX_TIMEOUTS {
                            return Err(Error::invalid(
                                self.name.clone(),
                                format!(
                                    "no samples at {:.1} MHz for {:.1} s",
                                    freq_hz / 1e6,
                                    RECV_TIMEOUT_S * f64::from(MAX_TIMEOUTS)
                                ),
                            ));
                        }
                        continue;
                    }
                    // An overflow in a one-shot capture: the samples are not contiguous; retry the
                    // whole capture would hide a host too slow for the rate, so say so instead.
                    uhd::ReceiveErrorKind::Overflow | uhd::ReceiveErrorKind::OutOfSequence => {
                        return Err(Error::invalid(
                            self.name.clone(),
                            format!(
                                "samples lost at {:.1} MHz (overflow): lower the rate or close other load",
                                freq_hz / 1e6
                            ),
                        ));
                    }
                    _ => return Err(uhd_err("receive", format!("{:?}", err.kind()))),
                }
            }
            timeouts = 0;
            got += md.samples();
        }
        let samples = raw[settle..]
            .iter()
            .map(|v| {
                Complex32::new(
                    f32::from(v.re) / SC16_FULL_SCALE,
                    f32::from(v.im) / SC16_FULL_SCALE,
                )
            })
            .collect();
        Ok(SweepCapture {
            samples,
            sample_rate: self.rate,
            center_frequency_hz: freq,
        })
    }
}
