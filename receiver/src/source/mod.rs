//! Live sample sources for the streaming pipeline: stdin or a FIFO, a TCP client, and a USRP (feature
//! `uhd`), beside the capture files of `iq`. Each yields the `iq` chunks, with a typed end of stream.
//!
//! A source only reads: it never drops or buffers beyond one chunk. Dropping whole chunks when
//! the pipeline falls behind is the pipeline's job (it owns the channels); the chunk indices it keeps
//! counting make every drop a flagged gap.

pub mod bytes;
pub mod file;
pub mod spec;
pub mod tcp;
#[cfg(feature = "uhd")]
pub mod uhd;
#[cfg(feature = "uhd")]
pub mod uhd_sweep;

pub use bytes::ByteStream;
pub use file::FileSource;
pub use spec::{SourceSpec, SCHEMES};
pub use tcp::{connect, TcpPolicy};

use crate::iq::{Datatype, SampleChunk};
use crate::Result;

/// What a stream says about itself (or what the user says about it, for raw streams).
#[derive(Debug, Clone, PartialEq)]
pub struct StreamInfo {
    /// The source as the user named it (for log lines).
    pub name: String,
    pub sample_rate: f64,
    pub center_frequency: Option<f64>,
    /// The sample format on the wire or in the file.
    pub datatype: Datatype,
    /// A live source (radio, socket, pipe) delivers at its own pace and cannot be held back.
    pub live: bool,
}

/// Why a stream ended. None of these is an error: they are logged and the pipeline flushes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StreamEnd {
    /// The capture, pipe or connection ended on a sample boundary.
    Eof,
    /// The stream ended inside a sample: these bytes were left over and dropped.
    PartialSample { stray_bytes: usize },
    /// No byte arrived for this long: the peer is taken as gone.
    Idle { after_s: f64 },
}

impl std::fmt::Display for StreamEnd {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StreamEnd::Eof => write!(f, "end of stream"),
            StreamEnd::PartialSample { stray_bytes } => write!(
                f,
                "stream ended inside a sample ({stray_bytes} stray bytes dropped)"
            ),
            StreamEnd::Idle { after_s } => {
                write!(f, "no data for {after_s:.1} s: peer taken as gone")
            }
        }
    }
}

/// The next thing a source has.
#[derive(Debug, Clone, PartialEq)]
pub enum Next {
    Chunk(SampleChunk),
    End(StreamEnd),
}

/// A source of sample chunks. `next` blocks until a chunk of at most `max_samples` is there (a live
/// source returns what it has once at least one sample arrived), or the stream ends; after `End` it
/// keeps returning `End`. Errors are I/O failures that are not a normal end (they name the source).
pub trait SampleSource: Send + std::fmt::Debug {
    fn info(&self) -> &StreamInfo;
    fn next(&mut self, max_samples: usize) -> Result<Next>;
}
