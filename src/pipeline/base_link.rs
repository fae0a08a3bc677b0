//! The base link's wire format: JSON lines from `cellnav base` to `cellnav stream --base tcp://...`.
//!
//! Lines, each one JSON object with a `type`:
//! `{"type":"hello","version":1,"position":[x,y,z],"clock_m":C}` first (the surveyed ENU position and
//! c*dt_base in metres), then `{"type":"pr",...}` rows with the `track` CSV's fields, `{"type":"progress",
//! "t_s":T}` meaning "no row before T follows", `{"type":"alive"}` after a second without any other
//! line, and `{"type":"end"}` when the base's source ended.
//! A subscriber that connects late gets the hello and the last [`BACKLOG_S`] of rows first.

use navigator::track::TrackRow;
use serde::{Deserialize, Serialize};

/// Protocol version in the hello line.
pub const VERSION: u32 = 1;
/// History kept for late subscribers, s: one SFN period (10.24 s), the longest a UAV row can be
/// behind a base row and still pair with it (navigator::track::SFN_PERIOD_S).
pub const BACKLOG_S: f64 = navigator::track::SFN_PERIOD_S;

/// One line of the base link.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum BaseLine {
    Hello {
        version: u32,
        position: [f64; 3],
        clock_m: f64,
    },
    Pr {
        t_s: f64,
        pci: u16,
        sfn: u16,
        frame_start_sample: f64,
        pseudorange_m: f64,
        doppler_hz: f64,
        cn0_dbhz: f64,
        locked: bool,
        sigma_m: f64,
    },
    Progress {
        t_s: f64,
    },
    /// Sent when nothing else was for a second (the base may be acquiring): the link is alive.
    Alive,
    End,
}

impl BaseLine {
    pub fn from_row(r: &TrackRow) -> Self {
        BaseLine::Pr {
            t_s: r.t_s,
            pci: r.pci,
            sfn: r.sfn,
            frame_start_sample: r.frame_start_sample,
            pseudorange_m: r.pseudorange_m,
            doppler_hz: r.doppler_hz,
            cn0_dbhz: r.cn0_dbhz,
            locked: r.locked,
            sigma_m: r.sigma_m,
        }
    }

    /// The row of a `pr` line.
    pub fn row(&self) -> Option<TrackRow> {
        match *self {
            BaseLine::Pr {
                t_s,
                pci,
                sfn,
                frame_start_sample,
                pseudorange_m,
                doppler_hz,
                cn0_dbhz,
                locked,
                sigma_m,
            } => Some(TrackRow {
                t_s,
                pci,
                sfn,
                frame_start_sample,
                pseudorange_m,
                doppler_hz,
                cn0_dbhz,
                locked,
                sigma_m,
            }),
            _ => None,
        }
    }

    /// The line as sent (no newline).
    pub fn to_line(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }

    /// Parses one received line; the error says what is wrong with it.
    pub fn parse(line: &str) -> Result<Self, String> {
        let b: BaseLine = serde_json::from_str(line.trim()).map_err(|e| e.to_string())?;
        let finite = match &b {
            BaseLine::Hello {
                position, clock_m, ..
            } => position.iter().all(|v| v.is_finite()) && clock_m.is_finite(),
            BaseLine::Pr {
                t_s, pseudorange_m, ..
            } => t_s.is_finite() && pseudorange_m.is_finite(),
            BaseLine::Progress { t_s } => !t_s.is_nan(),
            BaseLine::Alive | BaseLine::End => true,
        };
        if !finite {
            return Err("non-finite number".into());
        }
        Ok(b)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // Tests may unwrap (project rules).
mod tests {
    use super::*;

    #[test]
    fn rows_round_trip_exactly() {
        let r = TrackRow {
            t_s: 1_796_126_400.012_345_6,
            pci: 17,
            sfn: 1023,
            frame_start_sample: 12_345.678_9,
            pseudorange_m: -1_234_567.891_234_5,
            doppler_hz: -12.5,
            cn0_dbhz: 61.25,
            locked: true,
            sigma_m: 0.123,
        };
        let line = BaseLine::from_row(&r).to_line();
        assert_eq!(BaseLine::parse(&line).unwrap().row(), Some(r));
    }

    #[test]
    fn garbage_and_unknown_fields_are_rejected_with_a_reason() {
        assert!(BaseLine::parse("not json").is_err());
        assert!(BaseLine::parse(r#"{"type":"progress","t_s":1,"extra":2}"#).is_err());
        assert!(BaseLine::parse(r#"{"type":"launch"}"#).is_err());
        assert_eq!(BaseLine::parse(r#"{"type":"end"}"#).unwrap(), BaseLine::End);
    }
}
