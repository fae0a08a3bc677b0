//! A minimal RIFF/WAVE chunk walker: finds the `data` chunk's extent (to catch truncated files before
//! hound does) and the SDR#/HDSDR `auxi` chunk (recording start time and centre frequency).
//!
//! `auxi` layout (HDSDR/SDR# convention, little endian): SYSTEMTIME StartTime (8 x u16: year, month,
//! day-of-week, day, hour, minute, second, millisecond), SYSTEMTIME StopTime, u32 CentreFreq (Hz), then
//! ADFrequency, IFFrequency, Bandwidth, IQOffset, ... which cellnav does not need. The start time is read
//! as UTC: the writers do not record a zone, and GPS-disciplined recorders run on UTC.

use crate::time::Timestamp;
use crate::{Error, Result};
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

/// Bytes of a RIFF chunk header (4-byte id + u32 size).
const CHUNK_HEADER: u64 = 8;
/// Bytes of the `auxi` fields cellnav reads: two SYSTEMTIMEs (16 bytes each) + the u32 centre frequency.
const AUXI_MIN_LEN: usize = 36;
/// Largest `auxi` chunk read into memory; real ones are 164 bytes.
const AUXI_MAX_LEN: u32 = 4096;

/// What the walker found.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct RiffLayout {
    /// Byte offset of the first sample.
    pub data_offset: u64,
    /// Size of the `data` chunk as its header declares it (checked against the file).
    pub data_len: u64,
    /// `auxi` start time, if the chunk is there and the time is set.
    pub auxi_start: Option<Timestamp>,
    /// `auxi` centre frequency (Hz), if the chunk is there and the frequency is non-zero.
    pub auxi_frequency: Option<f64>,
}

/// Walks the chunks of the WAV file at `path`.
pub(crate) fn walk(path: &Path) -> Result<RiffLayout> {
    let mut f = File::open(path).map_err(|e| Error::io(path, e))?;
    let file_len = f.metadata().map_err(|e| Error::io(path, e))?.len();
    let mut hdr = [0u8; 12];
    f.read_exact(&mut hdr)
        .map_err(|_| Error::format(path, "not a WAV file: shorter than a RIFF header"))?;
    if &hdr[0..4] != b"RIFF" || &hdr[8..12] != b"WAVE" {
        return Err(Error::format(path, "not a WAV file: no RIFF/WAVE header"));
    }
    let mut pos = 12u64;
    let mut auxi_start = None;
    let mut auxi_frequency = None;
    loop {
        if pos + CHUNK_HEADER > file_len {
            return Err(Error::format(path, "truncated WAV: no data chunk"));
        }
        let mut ch = [0u8; 8];
        f.seek(SeekFrom::Start(pos))
            .and_then(|_| f.read_exact(&mut ch))
            .map_err(|e| Error::io(path, e))?;
        let id = [ch[0], ch[1], ch[2], ch[3]];
        let size = u32::from_le_bytes([ch[4], ch[5], ch[6], ch[7]]);
        let body = pos + CHUNK_HEADER;
        match &id {
            b"data" => {
                let data_len = u64::from(size);
                if body + data_len > file_len {
                    return Err(Error::format(
                        path,
                        format!(
                            "truncated WAV: the data chunk declares {data_len} bytes but the file \
                             holds {} after its header",
                            file_len - body
                        ),
                    ));
                }
                return Ok(RiffLayout {
                    data_offset: body,
                    data_len,
                    auxi_start,
                    auxi_frequency,
                });
            }
            b"auxi" if (AUXI_MIN_LEN as u32..=AUXI_MAX_LEN).contains(&size) => {
                let mut buf = vec![0u8; size as usize];
                f.read_exact(&mut buf)
                    .map_err(|_| Error::format(path, "truncated WAV: auxi chunk cut short"))?;
                auxi_start = systemtime(&buf[0..16]);
                let hz = u32::from_le_bytes([buf[32], buf[33], buf[34], buf[35]]);
                auxi_frequency = (hz > 0).then_some(f64::from(hz));
            }
            _ => {}
        }
        // RIFF chunks are padded to an even size.
        pos = body + u64::from(size) + u64::from(size & 1);
    }
}

/// A Windows SYSTEMTIME (8 little-endian u16) as UTC; None if unset (year 0) or not a valid date.
fn systemtime(b: &[u8]) -> Option<Timestamp> {
    let w = |i: usize| u16::from_le_bytes([b[2 * i], b[2 * i + 1]]);
    let (year, month, day) = (w(0), w(1), w(3));
    let (hour, minute, second, milli) = (w(4), w(5), w(6), w(7));
    if year == 0 {
        return None;
    }
    let month = time::Month::try_from(u8::try_from(month).ok()?).ok()?;
    let date =
        time::Date::from_calendar_date(i32::from(year), month, u8::try_from(day).ok()?).ok()?;
    let t = time::Time::from_hms_milli(
        u8::try_from(hour).ok()?,
        u8::try_from(minute).ok()?,
        u8::try_from(second).ok()?,
        milli,
    )
    .ok()?;
    let dt = time::PrimitiveDateTime::new(date, t).assume_utc();
    Some(Timestamp::new(dt.unix_timestamp(), f64::from(milli) * 1e-3))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn systemtime_decodes_to_utc() {
        let words: [u16; 8] = [2026, 12, 2, 1, 12, 0, 30, 250];
        let b: Vec<u8> = words.iter().flat_map(|w| w.to_le_bytes()).collect();
        let t = systemtime(&b).expect("valid");
        let want = Timestamp::parse_rfc3339("2026-12-01T12:00:30.250Z").expect("valid");
        assert_eq!(t.secs, want.secs);
        assert!((t.frac - 0.25).abs() < 1e-12);
        assert_eq!(systemtime(&[0u8; 16]), None);
    }
}
