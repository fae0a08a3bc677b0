//! The USRP source (cargo feature `uhd`, over Debian's libuhd): sets rate, frequency, gain and antenna,
//! streams sc16 continuously, and takes sample times and overflows from UHD's receive metadata.
//!
//! Sample 0 is at the device time of the first packet (GPS-disciplined devices: UTC; set the device
//! time first, e.g. `uhd_usrp_probe`/PPS, else it counts from power-up). An overflow ("O") reported
//! by UHD becomes a flagged gap: the next packet's device time says how many samples were lost. The
//! device handle lives for the rest of the process (one radio per run; the streamer borrows it).

use super::{Next, SampleSource, StreamEnd, StreamInfo};
use crate::iq::{Datatype, Gap, SampleChunk};
use crate::time::Timestamp;
use crate::{Complex32, Error, Result};
use num_complex::Complex;

/// Scale of sc16 samples to full scale 1.0 (as `iq::decode`: 2^15).
const SC16_FULL_SCALE: f32 = 32768.0;
/// Receive call timeout, s: UHD's own default (packets arrive every few hundred microseconds).
const RECV_TIMEOUT_S: f64 = 0.1;
/// Consecutive receive timeouts that end the stream (1 s without a packet: the radio is gone).
const MAX_TIMEOUTS: u32 = 10;

/// What to tune the radio to.
#[derive(Debug, Clone, PartialEq)]
pub struct UhdConfig {
    /// UHD device arguments (e.g. `type=b200`; empty: the first device found).
    pub args: String,
    pub rate: f64,
    pub freq: f64,
    pub gain: Option<f64>,
    pub antenna: Option<String>,
}

/// A streaming USRP.
pub struct UhdSource {
    rx: uhd::ReceiveStreamer<'static, Complex<i16>>,
    info: StreamInfo,
    buf: Vec<Complex<i16>>,
    start: Option<(i64, f64)>,
    next_sample: u64,
    pending_gap: u64,
    timeouts: u32,
}

impl std::fmt::Debug for UhdSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("UhdSource")
            .field("info", &self.info)
            .finish()
    }
}

fn uhd_err(what: &str, e: impl std::fmt::Display) -> Error {
    Error::invalid(format!("USRP {what}"), e.to_string())
}

impl UhdSource {
    /// Opens, tunes and starts the radio.
    pub fn open(cfg: &UhdConfig) -> Result<Self> {
        let name = format!("uhd:{}", cfg.args);
        let mut usrp = uhd::Usrp::open(&cfg.args).map_err(|e| uhd_err(&name, e))?;
        usrp.set_rx_sample_rate(cfg.rate, 0)
            .map_err(|e| uhd_err("sample rate", e))?;
        usrp.set_rx_frequency(&uhd::TuneRequest::with_frequency(cfg.freq), 0)
            .map_err(|e| uhd_err("frequency", e))?;
        if let Some(g) = cfg.gain {
            usrp.set_rx_gain(g, 0, "").map_err(|e| uhd_err("gain", e))?;
        }
        if let Some(a) = &cfg.antenna {
            usrp.set_rx_antenna(a, 0)
                .map_err(|e| uhd_err("antenna", e))?;
        }
        let rate = usrp
            .get_rx_sample_rate(0)
            .map_err(|e| uhd_err("sample rate", e))?;
        let freq = usrp
            .get_rx_frequency(0)
            .map_err(|e| uhd_err("frequency", e))?;
        // The streamer borrows the device for as long as it streams: the process's lifetime.
        let usrp: &'static mut uhd::Usrp = Box::leak(Box::new(usrp));
        let mut rx = usrp
            .get_rx_stream(&uhd::StreamArgs::<Complex<i16>>::new("sc16"))
            .map_err(|e| uhd_err("stream", e))?;
        rx.send_command(&uhd::StreamCommand {
            command_type: uhd::StreamCommandType::StartContinuous,
            time: uhd::StreamTime::Now,
        })
        .map_err(|e| uhd_err("start", e))?;
        tracing::info!("{name}: streaming at {rate} Hz, {freq} Hz");
        Ok(UhdSource {
            rx,
            info: StreamInfo {
                name,
                sample_rate: rate,
                center_frequency: Some(freq),
                datatype: Datatype::Ci16Le,
                live: true,
            },
            buf: Vec::new(),
            start: None,
            next_sample: 0,
            pending_gap: 0,
            timeouts: 0,
        })
    }
}

impl SampleSource for UhdSource {
    fn info(&self) -> &StreamInfo {
        &self.info
    }

    fn next(&mut self, max_samples: usize) -> Result<Next> {
        self.buf.resize(max_samples.max(1), Complex::new(0, 0));
        loop {
            let md = self
                .rx
                .receive(&mut [&mut self.buf[..]], RECV_TIMEOUT_S, false)
                .map_err(|e| uhd_err("receive", e))?;
            if let Some(err) = md.last_error() {
                match err.kind() {
                    uhd::ReceiveErrorKind::Timeout => {
                        self.timeouts += 1;
                        if self.timeouts >= MAX_TIMEOUTS {
                            return Ok(Next::End(StreamEnd::Idle {
                                after_s: RECV_TIMEOUT_S * f64::from(MAX_TIMEOUTS),
                            }));
                        }
                        continue;
                    }
                    // Overflow: samples were lost; the next packet's time says how many.
                    uhd::ReceiveErrorKind::Overflow | uhd::ReceiveErrorKind::OutOfSequence => {
                        continue
                    }
                    _ => return Err(uhd_err("receive", format!("{:?}", err.kind()))),
                }
            }
            self.timeouts = 0;
            let n = md.samples();
            if n == 0 {
                continue;
            }
            let fs = self.info.sample_rate;
            let ts = md.time_spec().map(|t| (t.seconds, t.fraction));
            let start = *self.start.get_or_insert(ts.unwrap_or((0, 0.0)));
            if let Some((s, f)) = ts {
                // Where this packet is on the device clock, in samples from sample 0.
                let at = ((s - start.0) as f64 + (f - start.1)) * fs;
                let idx = at.round().max(0.0) as u64;
                if idx > self.next_sample {
                    self.pending_gap += idx - self.next_sample;
                    self.next_sample = idx;
                }
            }
            let samples: Vec<Complex32> = self.buf[..n]
                .iter()
                .map(|c| {
                    Complex32::new(
                        f32::from(c.re) / SC16_FULL_SCALE,
                        f32::from(c.im) / SC16_FULL_SCALE,
                    )
                })
                .collect();
            let t0 = Timestamp::new(start.0, start.1);
            let chunk = SampleChunk {
                first_sample: self.next_sample,
                time: t0.at_sample(self.next_sample, fs),
                gap_before: (self.pending_gap > 0).then_some(Gap {
                    samples: self.pending_gap,
                }),
                non_finite: 0,
                samples,
            };
            self.pending_gap = 0;
            self.next_sample += n as u64;
            return Ok(Next::Chunk(chunk));
        }
    }
}
