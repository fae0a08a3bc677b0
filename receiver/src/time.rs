//! Capture time: whole UNIX seconds plus a fraction, so that sample times keep sub-nanosecond resolution.
//! An f64 of UNIX seconds resolves only ~0.24 us (72 m of range), so it is never used for pseudoranges.

use serde::{Deserialize, Serialize};

/// A point in time as whole seconds since the UNIX epoch plus a fraction in [0, 1).
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd, Serialize, Deserialize, Default)]
pub struct Timestamp {
    /// Whole seconds since 1970-01-01T00:00:00Z.
    pub secs: i64,
    /// Fraction of a second, in [0, 1).
    pub frac: f64,
}

impl Timestamp {
    /// Builds a normalised timestamp from whole seconds and any fraction.
    pub fn new(secs: i64, frac: f64) -> Self {
        let whole = frac.floor();
        Timestamp {
            secs: secs + whole as i64,
            frac: frac - whole,
        }
    }

    /// Parses an RFC 3339 / ISO 8601 datetime such as SigMF's `core:datetime` ("2026-12-01T12:00:00.000Z").
    pub fn parse_rfc3339(s: &str) -> Option<Self> {
        let dt =
            time::OffsetDateTime::parse(s, &time::format_description::well_known::Rfc3339).ok()?;
        Some(Timestamp::new(
            dt.unix_timestamp(),
            f64::from(dt.nanosecond()) * 1e-9,
        ))
    }

    /// Formats as RFC 3339 UTC with nanoseconds.
    pub fn to_rfc3339(&self) -> String {
        let nanos = (self.frac * 1e9).round() as i128;
        let total = i128::from(self.secs) * 1_000_000_000 + nanos;
        match time::OffsetDateTime::from_unix_timestamp_nanos(total) {
            Ok(dt) => dt
                .format(&time::format_description::well_known::Rfc3339)
                .unwrap_or_default(),
            Err(_) => String::new(),
        }
    }

    /// This time plus `dt` seconds (dt may be large: it is split before adding).
    pub fn add_seconds(&self, dt: f64) -> Self {
        let whole = dt.floor();
        Timestamp::new(self.secs + whole as i64, self.frac + (dt - whole))
    }

    /// The time of sample `k` of a capture that starts at `self` and is sampled at `fs` Hz.
    /// Exact to well below a picosecond for any practical capture length.
    pub fn at_sample(&self, k: u64, fs: f64) -> Self {
        // Split k so that k_hi/fs stays an exact-ish big step and k_lo/fs a small one.
        let fs_int = fs.round();
        if fs_int == fs && fs_int > 0.0 && fs_int < 1e15 {
            let fsi = fs_int as u64;
            let whole = k / fsi;
            let rem = k % fsi;
            Timestamp::new(self.secs + whole as i64, self.frac + rem as f64 / fs)
        } else {
            self.add_seconds(k as f64 / fs)
        }
    }

    /// Seconds from `other` to `self` (small differences keep full precision).
    pub fn seconds_since(&self, other: &Timestamp) -> f64 {
        (self.secs - other.secs) as f64 + (self.frac - other.frac)
    }

    /// As f64 UNIX seconds: for files and display only, never for ranging.
    pub fn as_f64(&self) -> f64 {
        self.secs as f64 + self.frac
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_sigmf_datetime() {
        let t = Timestamp::parse_rfc3339("2026-12-01T12:00:00.250Z").expect("parses");
        assert_eq!(t.secs, 1_796_126_400);
        assert!((t.frac - 0.25).abs() < 1e-12);
    }

    #[test]
    fn sample_time_keeps_sub_nanosecond_resolution_after_hours() {
        let t0 = Timestamp::new(1_796_126_400, 0.0);
        let fs = 30.72e6;
        // 3 hours of samples plus one sample.
        let k = (3.0 * 3600.0 * fs) as u64 + 1;
        let t = t0.at_sample(k, fs);
        let dt = t.seconds_since(&t0) - 3.0 * 3600.0;
        assert!((dt - 1.0 / fs).abs() < 1e-12, "dt = {dt}");
    }
}
