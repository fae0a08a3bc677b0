//! I/Q capture formats and sources: SigMF, raw UHD-style files, WAV I/Q; chunked readers that stream in
//! constant memory, each chunk carrying its first sample index and time; SigMF writers.
//!
//! Integer formats are normalised to full scale 1.0 (ci16 / 32768, ci8 / 128, cu8 (x - 127.5) / 128);
//! NaN/Inf samples are delivered as 0 and counted (`SampleChunk::non_finite`). See `reader` for how
//! formats are recognised and chunk times derived, and `sigmf_meta` for how data that is shorter or longer
//! than its metadata is detected.

pub mod capture_info;
pub mod chunk;
pub mod datatype;
pub mod decode;
pub mod raw;
pub mod reader;
mod riff;
pub mod sigmf_meta;
pub mod sigmf_writer;
mod wav;

pub use capture_info::{CaptureFormat, CaptureInfo, Segment};
pub use chunk::{Gap, SampleChunk};
pub use datatype::{Datatype, ALL_DATATYPES};
pub use decode::{decode_into, encode};
pub use raw::RawOptions;
pub use reader::{open, read_capture, CaptureReader};
pub use sigmf_writer::{SigmfWriter, SigmfWriterOptions, WriteStats};
