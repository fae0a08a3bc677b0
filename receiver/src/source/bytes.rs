//! Raw interleaved samples from any byte stream (stdin, a FIFO, a TCP socket): decoded into chunks
//! that count sample indices from the first byte, timed from a given start or the host clock.
//!
//! Reads return whatever the stream has (a chunk is cut at `max_samples`, or earlier when the stream
//! pauses after at least one whole sample), so a slow producer does not delay samples that are already
//! here. A read timeout on the underlying stream (`TimedOut`/`WouldBlock`) ends the stream as `Idle`.

use super::{Next, SampleSource, StreamEnd, StreamInfo};
use crate::iq::{decode_into, SampleChunk};
use crate::time::Timestamp;
use crate::{Complex32, Error, Result};
use std::io::{ErrorKind, Read};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

/// A byte stream of raw samples of one datatype.
#[derive(Debug)]
pub struct ByteStream<R: Read + Send + std::fmt::Debug> {
    inner: R,
    info: StreamInfo,
    /// Time of sample 0: given by the user, or the host clock when the first byte arrived.
    start: Option<Timestamp>,
    /// Bytes read but not yet decoded (a partial sample at the end of the last read).
    pending: Vec<u8>,
    buf: Vec<u8>,
    next_sample: u64,
    ended: Option<StreamEnd>,
    /// The read timeout set on `inner`, s (for the `Idle` report), if any.
    idle_s: Option<f64>,
    last_byte: Instant,
}

impl<R: Read + Send + std::fmt::Debug> ByteStream<R> {
    /// A stream described by `info`; sample 0 is at `start` (None: the host clock at the first byte).
    /// `idle_s` is the read timeout already set on `inner`, if any.
    pub fn new(inner: R, info: StreamInfo, start: Option<Timestamp>, idle_s: Option<f64>) -> Self {
        ByteStream {
            inner,
            info,
            start,
            pending: Vec::new(),
            buf: Vec::new(),
            next_sample: 0,
            ended: None,
            idle_s,
            last_byte: Instant::now(),
        }
    }

    /// Time of sample 0, once known.
    pub fn start(&self) -> Option<Timestamp> {
        self.start
    }
}

/// The host clock now as a `Timestamp`.
pub fn host_now() -> Timestamp {
    let d = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap_or_default();
    Timestamp::new(d.as_secs() as i64, f64::from(d.subsec_nanos()) * 1e-9)
}

impl<R: Read + Send + std::fmt::Debug> SampleSource for ByteStream<R> {
    fn info(&self) -> &StreamInfo {
        &self.info
    }

    fn next(&mut self, max_samples: usize) -> Result<Next> {
        if max_samples == 0 {
            return Err(Error::invalid("chunk size", "max_samples must be > 0"));
        }
        if let Some(e) = self.ended {
            return Ok(Next::End(e));
        }
        let bps = self.info.datatype.bytes_per_sample();
        let want = max_samples * bps;
        // The read buffer only grows (zeroed once): resizing it to a whole chunk before each read
        // zero-filled 0.5 MB per read at 30.72 Msps, where a TCP read brings 32 KB (memset was 7% of
        // the live pipeline's time).
        let mut have = self.pending.len();
        if self.buf.len() < want.max(have) {
            self.buf.resize(want.max(have), 0);
        }
        self.buf[..have].copy_from_slice(&self.pending);
        self.pending.clear();
        let mut end = None;
        // Read until a whole chunk, or at least one sample and the stream pauses (a short read).
        while have < want {
            match self.inner.read(&mut self.buf[have..want]) {
                Ok(0) => {
                    end = Some(StreamEnd::Eof);
                    break;
                }
                Ok(n) => {
                    let short = n < want - have;
                    have += n;
                    self.last_byte = Instant::now();
                    if self.start.is_none() {
                        self.start = Some(host_now());
                    }
                    if have >= bps && short {
                        break;
                    }
                }
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                    end = Some(StreamEnd::Idle {
                        after_s: self
                            .idle_s
                            .unwrap_or_else(|| self.last_byte.elapsed().as_secs_f64()),
                    });
                    break;
                }
                Err(e) => return Err(Error::io(&self.info.name, e)),
            }
        }
        let whole = have / bps;
        let rest = &self.buf[whole * bps..have];
        if let Some(e) = end {
            self.ended = Some(match e {
                StreamEnd::Eof if !rest.is_empty() => StreamEnd::PartialSample {
                    stray_bytes: rest.len(),
                },
                other => other,
            });
        } else {
            self.pending.extend_from_slice(rest);
        }
        if whole == 0 {
            return Ok(Next::End(self.ended.unwrap_or(StreamEnd::Eof)));
        }
        let mut samples = vec![Complex32::default(); whole];
        let non_finite = decode_into(self.info.datatype, &self.buf[..whole * bps], &mut samples);
        let t0 = self.start.unwrap_or_else(host_now);
        let chunk = SampleChunk {
            first_sample: self.next_sample,
            time: t0.at_sample(self.next_sample, self.info.sample_rate),
            gap_before: None,
            non_finite,
            samples,
        };
        self.next_sample += whole as u64;
        Ok(Next::Chunk(chunk))
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // Tests may unwrap (project rules).
mod tests {
    use super::*;
    use crate::iq::{encode, Datatype};

    fn info() -> StreamInfo {
        StreamInfo {
            name: "test".into(),
            sample_rate: 1000.0,
            center_frequency: None,
            datatype: Datatype::Ci16Le,
            live: true,
        }
    }

    #[test]
    fn decodes_in_chunks_and_reports_a_partial_sample_at_the_end() {
        let x: Vec<Complex32> = (0..10)
            .map(|i| Complex32::new(i as f32 / 16.0, -0.5))
            .collect();
        let mut bytes = Vec::new();
        encode(Datatype::Ci16Le, &x, &mut bytes);
        bytes.extend_from_slice(&[1, 2, 3]);
        let mut s = ByteStream::new(
            std::io::Cursor::new(bytes),
            info(),
            Some(Timestamp::new(100, 0.0)),
            None,
        );
        let mut got = Vec::new();
        let end = loop {
            match s.next(4).unwrap() {
                Next::Chunk(c) => {
                    assert_eq!(c.first_sample, got.len() as u64);
                    assert!(
                        (c.time.seconds_since(&Timestamp::new(100, 0.0))
                            - got.len() as f64 / 1000.0)
                            .abs()
                            < 1e-12
                    );
                    got.extend(c.samples);
                }
                Next::End(e) => break e,
            }
        };
        assert_eq!(got, x);
        assert_eq!(end, StreamEnd::PartialSample { stray_bytes: 3 });
        assert_eq!(s.next(4).unwrap(), Next::End(end));
    }

    #[test]
    fn an_empty_stream_ends_at_once() {
        let mut s = ByteStream::new(std::io::Cursor::new(Vec::new()), info(), None, None);
        assert_eq!(s.next(4).unwrap(), Next::End(StreamEnd::Eof));
    }
}
