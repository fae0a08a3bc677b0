//! I/Q capture formats and sources: SigMF, raw UHD-style files, WAV I/Q; chunked readers that stream in
//! constant memory, each chunk carrying its first sample index and time; SigMF writers.

pub mod chunk;

pub use chunk::{Gap, SampleChunk};
