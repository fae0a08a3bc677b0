//! A capture file as a pipeline source: the `iq` reader's chunks, at disk speed (not live: the
//! pipeline holds it back when downstream is busy instead of dropping).

use super::{Next, SampleSource, StreamEnd, StreamInfo};
use crate::iq::CaptureReader;
use crate::time::Timestamp;
use crate::Result;

/// A capture read in chunks.
#[derive(Debug)]
pub struct FileSource {
    reader: CaptureReader,
    info: StreamInfo,
}

impl FileSource {
    pub fn new(reader: CaptureReader) -> Self {
        let i = reader.info();
        let info = StreamInfo {
            name: i.path.display().to_string(),
            sample_rate: i.sample_rate,
            center_frequency: i.center_frequency,
            datatype: i.datatype,
            live: false,
        };
        FileSource { reader, info }
    }

    /// The capture's datetime (sample 0), if it has one.
    pub fn datetime(&self) -> Option<Timestamp> {
        self.reader.info().datetime
    }
}

impl SampleSource for FileSource {
    fn info(&self) -> &StreamInfo {
        &self.info
    }

    fn next(&mut self, max_samples: usize) -> Result<Next> {
        Ok(match self.reader.next_chunk(max_samples)? {
            Some(c) => Next::Chunk(c),
            None => Next::End(StreamEnd::Eof),
        })
    }
}
