//! The sample datatypes cellnav reads and writes, named as SigMF names them (`ci16_le`, `cf32_le`, ...).
//! Also maps the UHD/`rx_samples_to_file` names of raw captures (`sc16`, `fc32`, ...) onto them.

use crate::{Error, Result};
use serde::{Serialize, Serializer};

/// A complex interleaved (I, Q) sample format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Datatype {
    /// 32-bit IEEE float, little endian.
    Cf32Le,
    /// 32-bit IEEE float, big endian.
    Cf32Be,
    /// 64-bit IEEE float, little endian (converted to f32 on reading).
    Cf64Le,
    /// 64-bit IEEE float, big endian.
    Cf64Be,
    /// Signed 16-bit integer, little endian; full scale 32768.
    Ci16Le,
    /// Signed 16-bit integer, big endian.
    Ci16Be,
    /// Signed 8-bit integer (HackRF); full scale 128.
    Ci8,
    /// Unsigned 8-bit integer offset by 127.5 (RTL-SDR); full scale 128.
    Cu8,
}

/// Every datatype, for tests and help texts.
pub const ALL_DATATYPES: [Datatype; 8] = [
    Datatype::Cf32Le,
    Datatype::Cf32Be,
    Datatype::Cf64Le,
    Datatype::Cf64Be,
    Datatype::Ci16Le,
    Datatype::Ci16Be,
    Datatype::Ci8,
    Datatype::Cu8,
];

impl Datatype {
    /// Parses a SigMF `core:datatype` value. Real-valued and unsupported complex types are errors that
    /// say so (the caller adds the file name).
    pub fn parse_sigmf(s: &str) -> Result<Self> {
        let dt = match s {
            "cf32_le" => Datatype::Cf32Le,
            "cf32_be" => Datatype::Cf32Be,
            "cf64_le" => Datatype::Cf64Le,
            "cf64_be" => Datatype::Cf64Be,
            "ci16_le" => Datatype::Ci16Le,
            "ci16_be" => Datatype::Ci16Be,
            "ci8" => Datatype::Ci8,
            "cu8" => Datatype::Cu8,
            _ if s.starts_with('r') => {
                return Err(Error::invalid(
                    "datatype",
                    format!(
                        "{s:?} is real-valued; cellnav needs complex I/Q (cf32_le, ci16_le, ...)"
                    ),
                ))
            }
            _ => {
                return Err(Error::invalid(
                    "datatype",
                    format!(
                    "unknown or unsupported datatype {s:?} (supported: cf32_le/_be, cf64_le/_be, \
                         ci16_le/_be, ci8, cu8)"
                ),
                ))
            }
        };
        Ok(dt)
    }

    /// Parses a raw-file format name as UHD's tools write them: sc16 = ci16_le, fc32 = cf32_le,
    /// fc64 = cf64_le, sc8 = ci8, cu8 = cu8. SigMF names are accepted too.
    pub fn parse_raw(s: &str) -> Result<Self> {
        match s {
            "sc16" => Ok(Datatype::Ci16Le),
            "fc32" => Ok(Datatype::Cf32Le),
            "fc64" => Ok(Datatype::Cf64Le),
            "sc8" => Ok(Datatype::Ci8),
            "cu8" => Ok(Datatype::Cu8),
            _ => Datatype::parse_sigmf(s).map_err(|_| {
                Error::invalid(
                    "format",
                    format!("unknown raw format {s:?} (expected sc16, fc32, fc64, sc8 or cu8)"),
                )
            }),
        }
    }

    /// The SigMF `core:datatype` name.
    pub fn sigmf_name(&self) -> &'static str {
        match self {
            Datatype::Cf32Le => "cf32_le",
            Datatype::Cf32Be => "cf32_be",
            Datatype::Cf64Le => "cf64_le",
            Datatype::Cf64Be => "cf64_be",
            Datatype::Ci16Le => "ci16_le",
            Datatype::Ci16Be => "ci16_be",
            Datatype::Ci8 => "ci8",
            Datatype::Cu8 => "cu8",
        }
    }

    /// Bytes of one complex sample (I and Q together).
    pub fn bytes_per_sample(&self) -> usize {
        match self {
            Datatype::Cf64Le | Datatype::Cf64Be => 16,
            Datatype::Cf32Le | Datatype::Cf32Be => 8,
            Datatype::Ci16Le | Datatype::Ci16Be => 4,
            Datatype::Ci8 | Datatype::Cu8 => 2,
        }
    }

    /// Whether the format can hold NaN or infinity (only the float formats can).
    pub fn is_float(&self) -> bool {
        matches!(
            self,
            Datatype::Cf32Le | Datatype::Cf32Be | Datatype::Cf64Le | Datatype::Cf64Be
        )
    }
}

impl std::fmt::Display for Datatype {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.sigmf_name())
    }
}

impl Serialize for Datatype {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.serialize_str(self.sigmf_name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sigmf_names_round_trip_and_sizes() {
        for dt in ALL_DATATYPES {
            assert_eq!(Datatype::parse_sigmf(dt.sigmf_name()).ok(), Some(dt));
        }
        assert_eq!(Datatype::Ci16Le.bytes_per_sample(), 4);
        assert_eq!(Datatype::Cu8.bytes_per_sample(), 2);
        assert_eq!(Datatype::Cf64Be.bytes_per_sample(), 16);
    }

    #[test]
    fn raw_names_map_to_uhd_layouts() {
        assert_eq!(Datatype::parse_raw("sc16").ok(), Some(Datatype::Ci16Le));
        assert_eq!(Datatype::parse_raw("fc32").ok(), Some(Datatype::Cf32Le));
        assert_eq!(Datatype::parse_raw("fc64").ok(), Some(Datatype::Cf64Le));
        assert_eq!(Datatype::parse_raw("sc8").ok(), Some(Datatype::Ci8));
        assert_eq!(Datatype::parse_raw("cu8").ok(), Some(Datatype::Cu8));
        assert!(Datatype::parse_raw("s16").is_err());
    }

    #[test]
    fn real_and_unknown_datatypes_are_rejected() {
        assert!(Datatype::parse_sigmf("rf32_le").is_err());
        assert!(Datatype::parse_sigmf("ci32_le").is_err());
        assert!(Datatype::parse_sigmf("").is_err());
    }
}
