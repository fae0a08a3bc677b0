//! WAV I/Q captures (stereo, I left and Q right; 16-bit PCM or 32-bit float) read through hound, with
//! the centre frequency and start time from an SDR#/HDSDR `auxi` chunk where present.

use super::capture_info::{CaptureFormat, CaptureInfo, Segment};
use super::{decode, riff, Datatype};
use crate::{Complex32, Error, Result};
use std::fs::File;
use std::io::BufReader;
use std::path::Path;

/// hound's 16-bit PCM full scale, the same as ci16's.
const PCM16_FULL_SCALE: f32 = 32768.0;

/// An open WAV file positioned at some sample.
pub(crate) struct WavSource {
    reader: hound::WavReader<BufReader<File>>,
    float: bool,
}

impl std::fmt::Debug for WavSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WavSource")
            .field("spec", &self.reader.spec())
            .finish()
    }
}

/// Opens a WAV I/Q file and describes it.
pub(crate) fn open_wav(path: &Path) -> Result<(CaptureInfo, WavSource)> {
    let layout = riff::walk(path)?;
    let reader = hound::WavReader::open(path)
        .map_err(|e| Error::format(path, format!("not a readable WAV file: {e}")))?;
    let spec = reader.spec();
    if spec.channels != 2 {
        return Err(Error::format(
            path,
            format!(
                "WAV has {} channel(s); I/Q needs 2 (I left, Q right)",
                spec.channels
            ),
        ));
    }
    let (datatype, float) = match (spec.sample_format, spec.bits_per_sample) {
        (hound::SampleFormat::Int, 16) => (Datatype::Ci16Le, false),
        (hound::SampleFormat::Float, 32) => (Datatype::Cf32Le, true),
        (fmt, bits) => {
            return Err(Error::format(
                path,
                format!(
                    "WAV samples are {bits}-bit {fmt:?}; cellnav reads 16-bit PCM or 32-bit float"
                ),
            ))
        }
    };
    if spec.sample_rate == 0 {
        return Err(Error::format(path, "WAV sample rate is 0; it must be > 0"));
    }
    let block = u64::from(spec.channels) * u64::from(spec.bits_per_sample / 8);
    if layout.data_len % block != 0 {
        return Err(Error::format(
            path,
            format!(
                "truncated: the data chunk's {} bytes are not a whole number of {block}-byte I/Q frames",
                layout.data_len
            ),
        ));
    }
    let samples = u64::from(reader.duration());
    let info = CaptureInfo {
        path: path.to_path_buf(),
        data_path: path.to_path_buf(),
        format: CaptureFormat::Wav,
        datatype,
        sample_rate: f64::from(spec.sample_rate),
        center_frequency: layout.auxi_frequency,
        samples,
        datetime: layout.auxi_start,
        segments: vec![Segment {
            sample_start: 0,
            samples,
            center_frequency: layout.auxi_frequency,
            datetime: layout.auxi_start,
            byte_offset: layout.data_offset,
        }],
        non_finite: if float { None } else { Some(0) },
        description: None,
        gain_db: None,
    };
    Ok((info, WavSource { reader, float }))
}

impl WavSource {
    /// Moves to sample (I/Q frame) `k`.
    pub(crate) fn seek(&mut self, k: u64, path: &Path) -> Result<()> {
        // WAV sizes are u32, so every frame index of a valid file fits.
        let k = u32::try_from(k)
            .map_err(|_| Error::format(path, format!("sample {k} is beyond any WAV file")))?;
        self.reader.seek(k).map_err(|e| Error::io(path, e))
    }

    /// Reads `out.len()` samples at the current position; returns the non-finite count.
    pub(crate) fn fill(&mut self, out: &mut [Complex32], path: &Path) -> Result<u64> {
        let short = |e: hound::Error| Error::format(path, format!("WAV data ended early: {e}"));
        let eof = || Error::format(path, "WAV data ended early");
        if self.float {
            let mut it = self.reader.samples::<f32>();
            for o in out.iter_mut() {
                let re = it.next().ok_or_else(eof)?.map_err(short)?;
                let im = it.next().ok_or_else(eof)?.map_err(short)?;
                *o = Complex32::new(re, im);
            }
            Ok(decode::sanitize(out))
        } else {
            let s = 1.0 / PCM16_FULL_SCALE;
            let mut it = self.reader.samples::<i16>();
            for o in out.iter_mut() {
                let re = it.next().ok_or_else(eof)?.map_err(short)?;
                let im = it.next().ok_or_else(eof)?.map_err(short)?;
                *o = Complex32::new(f32::from(re) * s, f32::from(im) * s);
            }
            Ok(0)
        }
    }
}
