//! I/Q read throughput from a file in the page cache: ci16_le and cf32_le SigMF captures of 64 MB,
//! streamed with `CaptureReader::next_chunk_into`. Figures in Msamples/s (target >= 500).

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use num_complex::Complex32;
use receiver::iq::{self, Datatype, SampleChunk, SigmfWriter, SigmfWriterOptions};
use receiver::time::Timestamp;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Bytes of each test capture: large enough to dwarf per-call costs, small enough for the page cache.
const FILE_BYTES: usize = 64 << 20;

fn make_capture(base: &Path, dt: Datatype) {
    let n = FILE_BYTES / dt.bytes_per_sample();
    let mut w = SigmfWriter::create(base, SigmfWriterOptions::new(dt, 30.72e6)).expect("create");
    let block: Vec<Complex32> = (0..1 << 16)
        .map(|k| Complex32::from_polar(0.5, k as f32 * 0.001))
        .collect();
    let mut left = n;
    while left > 0 {
        let m = left.min(block.len());
        w.write(&block[..m]).expect("write");
        left -= m;
    }
    w.finish().expect("finish");
}

fn read_through(base: &Path, chunk_samples: usize) -> u64 {
    let mut r = iq::open(base, None).expect("open");
    let mut chunk = SampleChunk {
        first_sample: 0,
        time: Timestamp::default(),
        gap_before: None,
        non_finite: 0,
        samples: Vec::new(),
    };
    let mut n = 0;
    while r.next_chunk_into(chunk_samples, &mut chunk).expect("read") {
        n += chunk.samples.len() as u64;
    }
    n
}

/// The floor: plain `read` of the same file into a reused buffer, no conversion (bytes per second).
fn plain_read(path: &Path, buf: &mut [u8]) -> u64 {
    use std::io::Read;
    let mut f = std::fs::File::open(path).expect("open");
    let mut n = 0;
    loop {
        let k = f.read(buf).expect("read");
        if k == 0 {
            return n;
        }
        n += k as u64;
    }
}

fn bench(c: &mut Criterion) {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut g = c.benchmark_group("iq_read");
    g.sample_size(10);
    for dt in [Datatype::Ci16Le, Datatype::Cf32Le] {
        let base = dir.path().join(dt.sigmf_name());
        make_capture(&base, dt);
        let samples = (FILE_BYTES / dt.bytes_per_sample()) as u64;
        read_through(&base, 1 << 16); // warm the page cache
        let data = PathBuf::from(format!("{}.sigmf-data", base.display()));
        let mut buf = vec![0u8; 1 << 18];
        let t = Instant::now();
        for _ in 0..5 {
            assert_eq!(plain_read(&data, &mut buf), FILE_BYTES as u64);
        }
        let floor = (samples * 5) as f64 / t.elapsed().as_secs_f64() / 1e6;
        println!("iq_read {dt} plain read() without conversion: {floor:.0} Msamples/s");
        // The conversion alone, on a cache-resident block (no I/O).
        let raw = std::fs::read(&data).expect("read");
        let block = 1 << 14;
        let bytes = &raw[..block * dt.bytes_per_sample()];
        let mut out = vec![Complex32::new(0.0, 0.0); block];
        let t = Instant::now();
        let reps = 2000;
        for _ in 0..reps {
            std::hint::black_box(iq::decode_into(dt, std::hint::black_box(bytes), &mut out));
        }
        let conv = (block * reps) as f64 / t.elapsed().as_secs_f64() / 1e6;
        println!("iq_read {dt} conversion only: {conv:.0} Msamples/s");
        for chunk in [1usize << 14, 1 << 16, 1 << 20] {
            // A plain figure a person can compare, besides criterion's statistics.
            let t = Instant::now();
            let reps = 5;
            for _ in 0..reps {
                assert_eq!(read_through(&base, chunk), samples);
            }
            let ms = (samples * reps) as f64 / t.elapsed().as_secs_f64() / 1e6;
            println!("iq_read {dt} chunk {chunk}: {ms:.0} Msamples/s");
            g.throughput(Throughput::Elements(samples));
            g.bench_function(format!("{dt}/chunk_{chunk}"), |b| {
                b.iter(|| read_through(&base, chunk))
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
