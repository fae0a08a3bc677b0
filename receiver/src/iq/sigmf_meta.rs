//! Reading SigMF metadata (`NAME.sigmf-meta`, SigMF 1.x core namespace) into a `CaptureInfo`, checked
//! against the size of its data file.
//!
//! How "data shorter or longer than the meta says" is detected. SigMF 1.x has no global sample count: the
//! last capture segment runs to the end of the data file, so the data length itself defines the capture.
//! What the meta *does* claim, and what is checked:
//! - the data (minus every capture's `core:header_bytes` and the global `core:trailing_bytes`) must be a
//!   whole number of samples, else the file is truncated;
//! - every capture segment's `core:sample_start` must lie inside the data (a segment starting at or past
//!   the end means the data is shorter than the meta says);
//! - every annotation's `core:sample_start + core:sample_count` must lie inside the data (same);
//! - a global `core:sample_count`, which is not part of SigMF 1.2 but which some writers add, is honoured
//!   where present: the data must hold exactly that many samples (shorter and longer are both errors).
//!   Without it, extra data at the end cannot be told from a longer last segment, and is read.
//!
//! Also: captures must be sorted with the first at sample 0; `core:num_channels` other than 1 and
//! `core:metadata_only` recordings are rejected; `core:dataset` (a data file of another name) is followed.

use super::capture_info::{CaptureFormat, CaptureInfo, Segment};
use super::Datatype;
use crate::time::Timestamp;
use crate::{Error, Result};
use serde_json::{Map, Value};
use std::path::{Path, PathBuf};

/// Reads `meta_path`, finds its data file (`data_path` unless `core:dataset` names another) and checks
/// the two against each other. `user_path` is what the user typed, kept in the returned info.
pub(crate) fn open_sigmf(
    user_path: &Path,
    meta_path: &Path,
    data_path: &Path,
) -> Result<CaptureInfo> {
    let text = std::fs::read_to_string(meta_path).map_err(|e| Error::io(meta_path, e))?;
    let root: Value = serde_json::from_str(&text)
        .map_err(|e| Error::format(meta_path, format!("malformed SigMF metadata JSON: {e}")))?;
    let global = root
        .get("global")
        .and_then(Value::as_object)
        .ok_or_else(|| Error::format(meta_path, "no \"global\" object"))?;
    let g = read_global(global, meta_path, data_path)?;
    let raw_segs = read_captures(&root, meta_path)?;
    let samples = count_samples(&g, &raw_segs)?;
    check_annotations(&root, samples, meta_path, &g.data_path)?;

    let bps = g.datatype.bytes_per_sample() as u64;
    let mut segments = Vec::with_capacity(raw_segs.len());
    let mut header_sum = 0;
    for (i, s) in raw_segs.iter().enumerate() {
        header_sum += s.header_bytes;
        let end = raw_segs.get(i + 1).map_or(samples, |n| n.start);
        segments.push(Segment {
            sample_start: s.start,
            samples: end - s.start,
            center_frequency: s.frequency,
            datetime: s.datetime,
            byte_offset: header_sum + s.start * bps,
        });
    }
    Ok(CaptureInfo {
        path: user_path.to_path_buf(),
        data_path: g.data_path,
        format: CaptureFormat::Sigmf,
        datatype: g.datatype,
        sample_rate: g.sample_rate,
        center_frequency: segments[0].center_frequency,
        samples,
        datetime: segments[0].datetime,
        segments,
        non_finite: if g.datatype.is_float() { None } else { Some(0) },
        description: g.description,
        gain_db: gain_db(&root),
    })
}

/// What the `global` object says about the recording.
struct Global {
    datatype: Datatype,
    sample_rate: f64,
    trailing_bytes: u64,
    /// `core:sample_count`, not SigMF 1.2 but written by some tools.
    claimed_count: Option<u64>,
    description: Option<String>,
    /// The data file: `core:dataset` beside the meta, else the default name.
    data_path: PathBuf,
}

fn read_global(global: &Map<String, Value>, meta_path: &Path, data_path: &Path) -> Result<Global> {
    let bad = |msg: String| Error::format(meta_path, msg);
    let dt_name = global
        .get("core:datatype")
        .ok_or_else(|| bad("global has no core:datatype".into()))?
        .as_str()
        .ok_or_else(|| bad("core:datatype is not a string".into()))?;
    let datatype = Datatype::parse_sigmf(dt_name).map_err(|e| bad(e.to_string()))?;
    let sample_rate = global
        .get("core:sample_rate")
        .ok_or_else(|| bad("global has no core:sample_rate".into()))?
        .as_f64()
        .ok_or_else(|| bad("core:sample_rate is not a number".into()))?;
    if !(sample_rate.is_finite() && sample_rate > 0.0) {
        return Err(bad(format!("core:sample_rate {sample_rate} must be > 0")));
    }
    if let Some(n) = get_u64(global, "core:num_channels", meta_path)? {
        if n != 1 {
            return Err(bad(format!(
                "core:num_channels is {n}; cellnav reads single-channel recordings only"
            )));
        }
    }
    if global.get("core:metadata_only").and_then(Value::as_bool) == Some(true) {
        return Err(bad(
            "core:metadata_only is true: the recording has no samples".into(),
        ));
    }
    let trailing_bytes = get_u64(global, "core:trailing_bytes", meta_path)?.unwrap_or(0);
    let claimed_count = get_u64(global, "core:sample_count", meta_path)?;
    let description = global
        .get("core:description")
        .and_then(Value::as_str)
        .map(str::to_owned);
    let data_path: PathBuf = match global.get("core:dataset").and_then(Value::as_str) {
        Some(name) => meta_path
            .parent()
            .map(|d| d.join(name))
            .unwrap_or_else(|| PathBuf::from(name)),
        None => data_path.to_path_buf(),
    };
    Ok(Global {
        datatype,
        sample_rate,
        trailing_bytes,
        claimed_count,
        description,
        data_path,
    })
}

/// One capture segment as the meta gives it.
struct RawSegment {
    start: u64,
    header_bytes: u64,
    frequency: Option<f64>,
    datetime: Option<Timestamp>,
}

impl RawSegment {
    const WHOLE: RawSegment = RawSegment {
        start: 0,
        header_bytes: 0,
        frequency: None,
        datetime: None,
    };
}

/// The capture segments, sorted and starting at sample 0 (one segment from 0 when there are none).
fn read_captures(root: &Value, meta_path: &Path) -> Result<Vec<RawSegment>> {
    let bad = |msg: String| Error::format(meta_path, msg);
    let mut raw_segs: Vec<RawSegment> = Vec::new();
    match root.get("captures") {
        None | Some(Value::Null) => raw_segs.push(RawSegment::WHOLE),
        Some(Value::Array(caps)) => {
            for (i, c) in caps.iter().enumerate() {
                let c = c
                    .as_object()
                    .ok_or_else(|| bad(format!("captures[{i}] is not an object")))?;
                let start = get_u64(c, "core:sample_start", meta_path)?
                    .ok_or_else(|| bad(format!("captures[{i}] has no core:sample_start")))?;
                let header_bytes = get_u64(c, "core:header_bytes", meta_path)?.unwrap_or(0);
                let frequency = match c.get("core:frequency") {
                    None | Some(Value::Null) => None,
                    Some(v) => Some(v.as_f64().filter(|f| f.is_finite()).ok_or_else(|| {
                        bad(format!(
                            "captures[{i}] core:frequency is not a finite number"
                        ))
                    })?),
                };
                let datetime = match c.get("core:datetime") {
                    None | Some(Value::Null) => None,
                    Some(v) => {
                        let s = v.as_str().ok_or_else(|| {
                            bad(format!("captures[{i}] core:datetime is not a string"))
                        })?;
                        Some(Timestamp::parse_rfc3339(s).ok_or_else(|| {
                            bad(format!("captures[{i}] core:datetime {s:?} is not RFC 3339"))
                        })?)
                    }
                };
                if let Some(prev) = raw_segs.last().map(|s| s.start) {
                    if start <= prev {
                        return Err(bad(format!(
                            "captures are not sorted: captures[{i}] starts at sample {start}, \
                             the one before at {prev}"
                        )));
                    }
                }
                raw_segs.push(RawSegment {
                    start,
                    header_bytes,
                    frequency,
                    datetime,
                });
            }
            if raw_segs.is_empty() {
                raw_segs.push(RawSegment::WHOLE);
            }
        }
        Some(_) => return Err(bad("\"captures\" is not an array".into())),
    }
    if raw_segs[0].start != 0 {
        return Err(bad(format!(
            "captures[0] starts at sample {}; the first capture segment must start at 0",
            raw_segs[0].start
        )));
    }
    Ok(raw_segs)
}

/// The number of samples in the data file, checked against what the meta claims: headers and trailer
/// inside it, whole samples, `core:sample_count` when given, every segment starting inside the data.
fn count_samples(g: &Global, raw_segs: &[RawSegment]) -> Result<u64> {
    let data_path = &g.data_path;
    let trailing = g.trailing_bytes;
    let data_len = std::fs::metadata(data_path)
        .map_err(|e| Error::io(data_path, e))?
        .len();
    let headers: u64 = raw_segs.iter().map(|s| s.header_bytes).sum();
    let payload = data_len.checked_sub(headers + trailing).ok_or_else(|| {
        Error::format(
            data_path,
            format!(
                "data shorter than the meta says: {data_len} bytes, less than the \
                     {headers} header + {trailing} trailing bytes the meta declares"
            ),
        )
    })?;
    let bps = g.datatype.bytes_per_sample() as u64;
    if payload % bps != 0 {
        return Err(Error::format(
            data_path,
            format!(
                "truncated: {payload} bytes of sample data is not a whole number of {bps}-byte \
                 {} samples ({} left over)",
                g.datatype,
                payload % bps
            ),
        ));
    }
    let samples = payload / bps;
    if let Some(n) = g.claimed_count {
        if n != samples {
            let which = if samples < n { "shorter" } else { "longer" };
            return Err(Error::format(
                data_path,
                format!("data {which} than the meta says: it holds {samples} samples, core:sample_count is {n}"),
            ));
        }
    }
    for (i, s) in raw_segs.iter().enumerate().skip(1) {
        if s.start >= samples {
            return Err(Error::format(
                data_path,
                format!(
                    "data shorter than the meta says: captures[{i}] starts at sample {} but the \
                     data holds {samples} samples",
                    s.start
                ),
            ));
        }
    }
    Ok(samples)
}

/// `core:gain` (dB) from the global object, else from the first capture segment.
fn gain_db(root: &Value) -> Option<f64> {
    let first = root
        .get("captures")
        .and_then(Value::as_array)
        .and_then(|c| c.first());
    [root.get("global"), first]
        .into_iter()
        .flatten()
        .find_map(|o| o.get("core:gain").and_then(Value::as_f64))
        .filter(|g| g.is_finite())
}

fn check_annotations(root: &Value, samples: u64, meta_path: &Path, data_path: &Path) -> Result<()> {
    let Some(anns) = root.get("annotations").and_then(Value::as_array) else {
        return Ok(());
    };
    for (i, a) in anns.iter().enumerate() {
        let Some(a) = a.as_object() else {
            return Err(Error::format(
                meta_path,
                format!("annotations[{i}] is not an object"),
            ));
        };
        let start = get_u64(a, "core:sample_start", meta_path)?.unwrap_or(0);
        let count = get_u64(a, "core:sample_count", meta_path)?.unwrap_or(0);
        let end = start.saturating_add(count);
        if end > samples {
            return Err(Error::format(
                data_path,
                format!(
                    "data shorter than the meta says: annotations[{i}] ends at sample {end} but the \
                     data holds {samples} samples"
                ),
            ));
        }
    }
    Ok(())
}

/// An optional non-negative integer field; present but not such an integer is an error naming the key.
fn get_u64(obj: &Map<String, Value>, key: &str, path: &Path) -> Result<Option<u64>> {
    match obj.get(key) {
        None | Some(Value::Null) => Ok(None),
        Some(v) => v.as_u64().map(Some).ok_or_else(|| {
            Error::format(path, format!("{key} is {v}, not a non-negative integer"))
        }),
    }
}
