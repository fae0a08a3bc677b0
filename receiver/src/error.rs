//! The receiver crate's one error type.
//! Every variant names the input it is about, so that the CLI can print it as a one-line message.

use std::path::PathBuf;

/// Errors of the receiver crate. Faults *in the data* (gaps, NaN samples, loss of lock) are not errors:
/// they travel with the data as typed events.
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
    /// A capture or metadata file whose content is not what its format requires.
    #[error("{path}: {msg}")]
    Format { path: PathBuf, msg: String },
    /// A parameter outside its valid range (a flag, a config field, a cell parameter).
    #[error("invalid {what}: {msg}")]
    Invalid { what: String, msg: String },
    /// Another error, with what it concerns (a capture, a cell) in front.
    #[error("{context}")]
    Context {
        context: String,
        #[source]
        source: Box<Error>,
    },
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
    /// This error with `context` in front (printed as `context: error` by a cause-chain printer).
    pub fn context(self, context: impl Into<String>) -> Self {
        Error::Context {
            context: context.into(),
            source: Box::new(self),
        }
    }
}

pub type Result<T, E = Error> = std::result::Result<T, E>;
