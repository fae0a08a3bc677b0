//! The navigator crate's one error type.
//! Every variant names the input it is about (file and line where there is one), for one-line CLI messages.

use std::path::PathBuf;

/// Errors of the navigator crate. Faults in the data that the filter handles (outliers, stale base epochs,
/// unknown towers) are not errors: they are counted in [`crate::navigate::Counters`] and reported.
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
    /// A file whose content is not what its format requires; `line` is 1-based (0: the file as a whole).
    #[error("{path}:{line}: {msg}")]
    Format {
        path: PathBuf,
        line: usize,
        msg: String,
    },
    /// A parameter outside its valid range (a flag, a config field).
    #[error("invalid {what}: {msg}")]
    Invalid { what: String, msg: String },
}

impl Error {
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }
    pub fn format(path: impl Into<PathBuf>, line: usize, msg: impl Into<String>) -> Self {
        Error::Format {
            path: path.into(),
            line,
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

pub type Result<T, E = Error> = std::result::Result<T, E>;
