//! The `--source` argument: which kind of source a string names (`tcp://HOST:PORT`, `uhd:ARGS`, `-`,
//! or a path to a capture file or a FIFO). An unknown `scheme://` is an error that lists the schemes.

use crate::{Error, Result};
use std::path::PathBuf;

/// The schemes `--source` accepts, for help texts and the unknown-scheme error.
pub const SCHEMES: &str =
    "tcp://HOST:PORT (raw samples), uhd:ARGS (USRP), - (stdin), a capture file, a FIFO";

/// A parsed `--source`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SourceSpec {
    /// A capture file (SigMF, WAV, raw): read at disk speed, with backpressure.
    File(PathBuf),
    /// A FIFO (named pipe): raw samples, live.
    Fifo(PathBuf),
    /// Standard input: raw samples, live.
    Stdin,
    /// A TCP server sending raw interleaved samples: `host:port`.
    Tcp(String),
    /// A USRP through UHD, with UHD's device arguments (e.g. `type=b200`; empty: the first found).
    Uhd(String),
}

impl SourceSpec {
    /// Parses `s`; a path is checked for being a FIFO (anything else is a file, checked on open).
    pub fn parse(s: &str) -> Result<Self> {
        if s == "-" {
            return Ok(SourceSpec::Stdin);
        }
        if let Some(rest) = s.strip_prefix("tcp://") {
            let hostport = rest.trim_end_matches('/');
            let ok = hostport
                .rsplit_once(':')
                .is_some_and(|(h, p)| !h.is_empty() && p.parse::<u16>().is_ok());
            if !ok {
                return Err(Error::invalid(
                    format!("--source {s:?}"),
                    "expected tcp://HOST:PORT",
                ));
            }
            return Ok(SourceSpec::Tcp(hostport.to_string()));
        }
        if let Some(args) = s.strip_prefix("uhd:") {
            return Ok(SourceSpec::Uhd(args.trim_start_matches("//").to_string()));
        }
        if let Some((scheme, _)) = s.split_once("://") {
            return Err(Error::invalid(
                format!("--source {s:?}"),
                format!("unknown scheme {scheme:?}; the sources are: {SCHEMES}"),
            ));
        }
        let p = PathBuf::from(s);
        if is_fifo(&p) {
            return Ok(SourceSpec::Fifo(p));
        }
        Ok(SourceSpec::File(p))
    }

    /// Whether the source delivers at its own pace (it cannot be held back: chunks are dropped instead).
    pub fn is_live(&self) -> bool {
        !matches!(self, SourceSpec::File(_))
    }
}

#[cfg(unix)]
fn is_fifo(p: &std::path::Path) -> bool {
    use std::os::unix::fs::FileTypeExt;
    std::fs::metadata(p).is_ok_and(|m| m.file_type().is_fifo())
}

#[cfg(not(unix))]
fn is_fifo(_p: &std::path::Path) -> bool {
    false
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // Tests may unwrap (project rules).
mod tests {
    use super::*;

    #[test]
    fn parses_every_scheme() {
        assert_eq!(SourceSpec::parse("-").unwrap(), SourceSpec::Stdin);
        assert_eq!(
            SourceSpec::parse("tcp://127.0.0.1:5000").unwrap(),
            SourceSpec::Tcp("127.0.0.1:5000".into())
        );
        assert_eq!(
            SourceSpec::parse("uhd:type=b200").unwrap(),
            SourceSpec::Uhd("type=b200".into())
        );
        assert_eq!(
            SourceSpec::parse("cap.sigmf-meta").unwrap(),
            SourceSpec::File("cap.sigmf-meta".into())
        );
    }

    #[test]
    fn unknown_scheme_lists_the_schemes() {
        let e = SourceSpec::parse("udp://1.2.3.4:5")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("\"udp\"") && e.contains("tcp://HOST:PORT"),
            "{e}"
        );
        let e = SourceSpec::parse("tcp://nohost").unwrap_err().to_string();
        assert!(e.contains("tcp://HOST:PORT"), "{e}");
    }
}
