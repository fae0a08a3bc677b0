//! Opening a capture by name (SigMF, WAV or raw) and reading it in chunks in constant memory; each chunk
//! carries its first sample index and its time, and never spans two capture segments.
//!
//! Samples are read with plain buffered `read` calls into a reused byte buffer (cf32_le on a
//! little-endian host is read straight into the output): no memory map, so a 10 GB capture streams with
//! only one chunk in memory, and a file that shrinks under us is an error, not a SIGBUS.
//!
//! Chunk time: sample k of segment s is at `datetime(s) + (k - sample_start(s)) / fs`. A segment without
//! `core:datetime` continues the clock of the last segment before it that has one; with none at all,
//! times are seconds from the capture start (`Timestamp` 0 = sample 0).

use super::capture_info::{CaptureFormat, CaptureInfo};
use super::raw::{open_raw, RawOptions};
use super::sigmf_meta::open_sigmf;
use super::sigmf_writer::{strip_sigmf_ext, with_suffix};
use super::wav::{open_wav, WavSource};
use super::{decode, Datatype, SampleChunk};
use crate::time::Timestamp;
use crate::{Complex32, Error, Result};
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

/// Samples per internal read when a whole capture or a scan is read (4 Mi samples: 16-64 MB buffers).
const BULK_CHUNK: usize = 1 << 22;
/// Samples per read+convert step: 16 Ki samples (32-256 KB of raw bytes) stay in the L2 cache between
/// the read and the conversion; measured by bench/iq_read.rs (large single reads were ~2x slower).
const DECODE_BLOCK: usize = 1 << 14;

/// Where the samples come from.
#[derive(Debug)]
enum Source {
    /// SigMF data or a raw file: bytes at known offsets.
    Bytes {
        file: File,
        /// Current byte offset of `file`.
        file_pos: u64,
        scratch: Vec<u8>,
    },
    Wav(WavSource),
}

/// A capture opened for reading.
#[derive(Debug)]
pub struct CaptureReader {
    info: CaptureInfo,
    source: Source,
    /// Next sample to read.
    pos: u64,
    /// Per segment: the time reference (timestamp, sample index it belongs to).
    anchors: Vec<(Timestamp, u64)>,
    non_finite_seen: u64,
}

/// Opens the capture at `path`. The format comes from the name:
/// `NAME.sigmf-meta`, `NAME.sigmf-data`, or `NAME` with a sibling `NAME.sigmf-meta` -> SigMF;
/// `*.wav` -> WAV; anything else -> raw, which needs `raw` (format and rate).
/// `raw` given for a SigMF or WAV file is an error: those files state their own format, and silently
/// overriding it would misread them.
pub fn open(path: &Path, raw: Option<&RawOptions>) -> Result<CaptureReader> {
    let name = path.to_str().unwrap_or_default();
    let sigmf = if name.ends_with(".sigmf-meta") || name.ends_with(".sigmf-data") {
        Some(strip_sigmf_ext(path))
    } else if with_suffix(path, ".sigmf-meta").is_file() {
        Some(path.to_path_buf())
    } else {
        None
    };
    let is_wav = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("wav"));
    if raw.is_some() && (sigmf.is_some() || is_wav) {
        return Err(Error::format(
            path,
            "is a SigMF/WAV capture that states its own format; --format/--rate/--freq are for raw files",
        ));
    }
    let (info, source) = if let Some(base) = sigmf {
        let meta = with_suffix(&base, ".sigmf-meta");
        let data = with_suffix(&base, ".sigmf-data");
        let info = open_sigmf(path, &meta, &data)?;
        let src = bytes_source(&info.data_path)?;
        (info, src)
    } else if is_wav {
        let (info, src) = open_wav(path)?;
        (info, Source::Wav(src))
    } else if let Some(opts) = raw {
        let info = open_raw(path, opts)?;
        let src = bytes_source(path)?;
        (info, src)
    } else if name.ends_with(".sigmf") {
        return Err(Error::format(
            path,
            "SigMF archives (.sigmf tar files) are not read; extract the .sigmf-meta/.sigmf-data pair",
        ));
    } else if !path.exists() {
        return Err(Error::io(
            path,
            std::io::Error::new(
                std::io::ErrorKind::NotFound,
                "no such file (nor a NAME.sigmf-meta beside it)",
            ),
        ));
    } else {
        return Err(Error::format(
            path,
            "neither SigMF (no .sigmf-meta beside it) nor WAV; for a raw file give --format and --rate",
        ));
    };
    let anchors = time_anchors(&info);
    Ok(CaptureReader {
        info,
        source,
        pos: 0,
        anchors,
        non_finite_seen: 0,
    })
}

/// Reads a whole SigMF or WAV capture into memory (for small files: tests, examples, synthesised
/// captures). The returned info has `non_finite` set to the count of samples delivered as 0.
pub fn read_capture(path: &Path) -> Result<(CaptureInfo, Vec<Complex32>)> {
    let mut r = open(path, None)?;
    let x = r.read_all()?;
    let mut info = r.info.clone();
    info.non_finite = Some(r.non_finite_seen);
    Ok((info, x))
}

fn bytes_source(path: &Path) -> Result<Source> {
    let file = File::open(path).map_err(|e| Error::io(path, e))?;
    Ok(Source::Bytes {
        file,
        file_pos: 0,
        scratch: Vec::new(),
    })
}

fn time_anchors(info: &CaptureInfo) -> Vec<(Timestamp, u64)> {
    let mut last = (Timestamp::default(), 0u64);
    info.segments
        .iter()
        .map(|s| {
            if let Some(t) = s.datetime {
                last = (t, s.sample_start);
            }
            last
        })
        .collect()
}

impl CaptureReader {
    /// What is known about the capture.
    pub fn info(&self) -> &CaptureInfo {
        &self.info
    }

    /// Index of the next sample `next_chunk` returns.
    pub fn position(&self) -> u64 {
        self.pos
    }

    /// Non-finite samples delivered (as 0) so far.
    pub fn non_finite_seen(&self) -> u64 {
        self.non_finite_seen
    }

    /// The time of sample `k` (see the module doc for segments without a datetime).
    pub fn sample_time(&self, k: u64) -> Timestamp {
        let (t0, k0) = self.anchors[self.info.segment_index(k)];
        t0.at_sample(k - k0, self.info.sample_rate)
    }

    /// The next up to `max_samples` samples, cut at the end of the current capture segment;
    /// `None` at the end of the capture.
    pub fn next_chunk(&mut self, max_samples: usize) -> Result<Option<SampleChunk>> {
        let mut chunk = SampleChunk {
            first_sample: 0,
            time: Timestamp::default(),
            gap_before: None,
            non_finite: 0,
            samples: Vec::new(),
        };
        Ok(self
            .next_chunk_into(max_samples, &mut chunk)?
            .then_some(chunk))
    }

    /// As `next_chunk`, but refills `chunk` (reusing its allocation); returns false at the end.
    pub fn next_chunk_into(&mut self, max_samples: usize, chunk: &mut SampleChunk) -> Result<bool> {
        if max_samples == 0 {
            return Err(Error::invalid("chunk size", "max_samples must be > 0"));
        }
        if self.pos >= self.info.samples {
            chunk.samples.clear();
            return Ok(false);
        }
        let seg = &self.info.segments[self.info.segment_index(self.pos)];
        let n = (seg.end_sample() - self.pos).min(max_samples as u64) as usize;
        chunk.first_sample = self.pos;
        chunk.time = self.sample_time(self.pos);
        chunk.gap_before = None;
        // No clear(): `fill` overwrites every sample, so a reused buffer of the same size is not re-zeroed.
        chunk.samples.resize(n, Complex32::new(0.0, 0.0));
        chunk.non_finite = self.fill(&mut chunk.samples)?;
        Ok(true)
    }

    /// Moves to sample `sample` (`== samples` is the end: the next chunk is `None`).
    pub fn seek(&mut self, sample: u64) -> Result<()> {
        if sample > self.info.samples {
            return Err(Error::format(
                &self.info.path,
                format!(
                    "cannot seek to sample {sample}: the capture has {}",
                    self.info.samples
                ),
            ));
        }
        if let Source::Wav(w) = &mut self.source {
            if sample < self.info.samples {
                w.seek(sample, &self.info.path)?;
            }
        }
        self.pos = sample;
        Ok(())
    }

    /// Every sample from the current position to the end, in one vector (mind the size: 8 bytes a sample).
    pub fn read_all(&mut self) -> Result<Vec<Complex32>> {
        let rest = usize::try_from(self.info.samples - self.pos)
            .map_err(|_| Error::format(&self.info.path, "capture too large to read into memory"))?;
        let mut out = vec![Complex32::new(0.0, 0.0); rest];
        let mut done = 0;
        while done < rest {
            let seg = &self.info.segments[self.info.segment_index(self.pos)];
            let n = ((seg.end_sample() - self.pos) as usize).min(rest - done);
            self.fill(&mut out[done..done + n])?;
            done += n;
        }
        Ok(out)
    }

    /// Reads the whole capture once to count its non-finite samples (float formats only; integer formats
    /// cannot hold any), stores the count in `info().non_finite` and returns it. The position is kept.
    pub fn scan_non_finite(&mut self) -> Result<u64> {
        if let Some(n) = self.info.non_finite {
            return Ok(n);
        }
        let keep = self.pos;
        let seen_before = self.non_finite_seen;
        self.seek(0)?;
        let mut chunk = SampleChunk {
            first_sample: 0,
            time: Timestamp::default(),
            gap_before: None,
            non_finite: 0,
            samples: Vec::new(),
        };
        let mut total = 0;
        while self.next_chunk_into(BULK_CHUNK, &mut chunk)? {
            total += chunk.non_finite;
        }
        self.seek(keep)?;
        self.non_finite_seen = seen_before;
        self.info.non_finite = Some(total);
        Ok(total)
    }

    /// Reads `out.len()` samples from `pos` (which must stay inside one segment) and advances.
    fn fill(&mut self, out: &mut [Complex32]) -> Result<u64> {
        let path = &self.info.data_path;
        let bad = match &mut self.source {
            Source::Wav(w) => w.fill(out, path)?,
            Source::Bytes {
                file,
                file_pos,
                scratch,
            } => {
                let dt = self.info.datatype;
                let bps = dt.bytes_per_sample() as u64;
                let seg = &self.info.segments[self.info.segment_index(self.pos)];
                let at = seg.byte_offset + (self.pos - seg.sample_start) * bps;
                if *file_pos != at {
                    file.seek(SeekFrom::Start(at))
                        .map_err(|e| Error::io(path, e))?;
                    *file_pos = at;
                }
                let short = |e: std::io::Error| {
                    if e.kind() == std::io::ErrorKind::UnexpectedEof {
                        Error::format(
                            path,
                            "data ended early (did the file shrink while being read?)",
                        )
                    } else {
                        Error::io(path, e)
                    }
                };
                let bad = if dt == Datatype::Cf32Le && cfg!(target_endian = "little") {
                    // Same byte layout as Complex32 (two f32, repr(C)) on this host: read in place,
                    // block by block so that the non-finite check finds the block still in cache.
                    let mut bad = 0;
                    for block in out.chunks_mut(DECODE_BLOCK) {
                        file.read_exact(bytemuck::cast_slice_mut(block))
                            .map_err(short)?;
                        bad += decode::sanitize(block);
                    }
                    bad
                } else {
                    // Small blocks keep the raw bytes in cache between the read and the conversion.
                    let mut bad = 0;
                    for block in out.chunks_mut(DECODE_BLOCK) {
                        scratch.resize(block.len() * bps as usize, 0);
                        file.read_exact(scratch).map_err(short)?;
                        bad += decode::decode_into(dt, scratch, block);
                    }
                    bad
                };
                *file_pos += out.len() as u64 * bps;
                bad
            }
        };
        self.pos += out.len() as u64;
        self.non_finite_seen += bad;
        Ok(bad)
    }

    /// The container format.
    pub fn format(&self) -> CaptureFormat {
        self.info.format
    }
}
