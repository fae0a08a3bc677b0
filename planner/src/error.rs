//! The planner crate's one error type.
//! Every variant names the input it is about, so that the CLI can print it as a one-line message.

use std::path::PathBuf;

/// Errors of the planner crate. Faults in map data that can be skipped (a non-polygon feature, a footprint
/// with fewer than 3 distinct points) are counted in [`crate::map::SkipCounts`], not raised.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// An I/O error on a named file.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A file whose content is not what its format requires.
    #[error("{path}: {msg}")]
    Format { path: PathBuf, msg: String },
    /// A parameter outside its valid range (a flag, a config field, a tower position).
    #[error("invalid {what}: {msg}")]
    Invalid { what: String, msg: String },
    /// The grid would need more memory than the machine has (estimated before allocating).
    #[error("grid of {points} points needs about {need_mib} MiB, more than the {limit_mib} MiB available; use a coarser --resolution or smaller --bounds")]
    TooLarge {
        points: u64,
        need_mib: u64,
        limit_mib: u64,
    },
    /// The planning request cannot be met; the message names the blocking constraint.
    #[error("infeasible request: {0}")]
    Infeasible(String),
}

impl Error {
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }
    pub fn format(path: impl Into<PathBuf>, msg: impl Into<String>) -> Self {
        Error::Format {
            path: path.into(),
            msg: msg.into(),
        }
    }
    pub fn invalid(what: impl Into<String>, msg: impl Into<String>) -> Self {
        Error::Invalid {
            what: what.into(),
            msg: msg.into(),
        }
    }
}

/// The crate's result type.
pub type Result<T> = std::result::Result<T, Error>;
