//! I/Q layer through the library: every datatype (incl. big endian) in SigMF and raw files, WAV with and
//! without `auxi`, writer round trips, chunked reads against `read_all`, seeking, segments and chunk times.

use num_complex::Complex32;
use receiver::iq::{
    self, encode, CaptureReader, Datatype, RawOptions, SigmfWriter, SigmfWriterOptions,
    ALL_DATATYPES,
};
use receiver::time::Timestamp;
use serde_json::json;
use std::path::{Path, PathBuf};

/// A test signal inside full scale whose every sample differs from its neighbours.
fn signal(n: usize) -> Vec<Complex32> {
    (0..n)
        .map(|k| {
            let t = k as f32;
            Complex32::new(
                0.6 * (t * 0.0123).sin() + 0.3 * (t * 0.77).cos(),
                0.5 * (t * 0.031).cos() - 0.4 * (t * 0.29).sin(),
            )
        })
        .collect()
}

/// Quantisation tolerance of `dt` (half a code, both components).
fn tolerance(dt: Datatype) -> f32 {
    let half_code: f32 = match dt.bytes_per_sample() {
        4 => 0.5 / 32768.0,
        2 => 0.5 / 128.0,
        _ => 0.0,
    };
    half_code * std::f32::consts::SQRT_2 + 1e-7
}

fn write_sigmf(base: &Path, dt: Datatype, x: &[Complex32], meta: serde_json::Value) -> PathBuf {
    let mut bytes = Vec::new();
    encode(dt, x, &mut bytes);
    let data = PathBuf::from(format!("{}.sigmf-data", base.display()));
    std::fs::write(&data, bytes).expect("write data");
    let meta_path = PathBuf::from(format!("{}.sigmf-meta", base.display()));
    std::fs::write(&meta_path, meta.to_string()).expect("write meta");
    meta_path
}

fn basic_meta(dt: Datatype, fs: f64) -> serde_json::Value {
    json!({
        "global": {"core:datatype": dt.sigmf_name(), "core:sample_rate": fs, "core:version": "1.2.0"},
        "captures": [{"core:sample_start": 0, "core:frequency": 2.6e9, "core:datetime": "2026-12-01T12:00:00.5Z"}],
        "annotations": []
    })
}

fn assert_close(dt: Datatype, want: &[Complex32], got: &[Complex32]) {
    assert_eq!(want.len(), got.len(), "{dt}: length");
    let tol = tolerance(dt);
    for (k, (a, b)) in want.iter().zip(got).enumerate() {
        assert!((a - b).norm() <= tol, "{dt} sample {k}: want {a}, got {b}");
    }
}

#[test]
fn sigmf_reader_decodes_every_datatype_including_big_endian() {
    let dir = tempfile::tempdir().expect("tempdir");
    let x = signal(3001);
    for dt in ALL_DATATYPES {
        let base = dir.path().join(format!("cap_{}", dt.sigmf_name()));
        let meta = write_sigmf(&base, dt, &x, basic_meta(dt, 1.92e6));
        let (info, y) = iq::read_capture(&meta).expect("read");
        assert_eq!(info.datatype, dt);
        assert_eq!(info.samples, 3001);
        assert_eq!(info.center_frequency, Some(2.6e9));
        assert_close(dt, &x, &y);
        // The same capture named by its data file and by its base name.
        let (_, y2) = iq::read_capture(&PathBuf::from(format!("{}.sigmf-data", base.display())))
            .expect("by data");
        assert_eq!(y, y2);
        let (_, y3) = iq::read_capture(&base).expect("by base");
        assert_eq!(y, y3);
    }
}

#[test]
fn raw_reader_decodes_every_uhd_format() {
    let dir = tempfile::tempdir().expect("tempdir");
    let x = signal(1000);
    for name in ["sc16", "fc32", "fc64", "sc8", "cu8"] {
        let dt = Datatype::parse_raw(name).expect("format");
        let path = dir.path().join(format!("usrp_{name}.dat"));
        let mut bytes = Vec::new();
        encode(dt, &x, &mut bytes);
        std::fs::write(&path, bytes).expect("write");
        let opts = RawOptions {
            format: dt,
            sample_rate: 3.84e6,
            center_frequency: Some(7.5e8),
        };
        let mut r = iq::open(&path, Some(&opts)).expect("open raw");
        assert_eq!(r.info().samples, 1000);
        assert_eq!(r.info().center_frequency, Some(7.5e8));
        assert_eq!(r.info().datetime, None);
        let y = r.read_all().expect("read");
        assert_close(dt, &x, &y);
        // Without options a raw file is a clear error, not a guess.
        let err = iq::open(&path, None)
            .expect_err("needs options")
            .to_string();
        assert!(
            err.contains(&path.display().to_string()) && err.contains("--format"),
            "{err}"
        );
    }
}

#[test]
fn writer_round_trips_cf32_exactly_and_ci16_within_a_code() {
    let dir = tempfile::tempdir().expect("tempdir");
    let x = signal(20_000);
    for dt in [Datatype::Cf32Le, Datatype::Ci16Le] {
        let base = dir.path().join(format!("w_{dt}"));
        let mut o = SigmfWriterOptions::new(dt, 15.36e6);
        o.center_frequency = Some(1.8e9);
        o.datetime = Timestamp::parse_rfc3339("2026-12-01T12:00:00.000000001Z");
        let mut w = SigmfWriter::create(&base, o).expect("create");
        for part in x.chunks(777) {
            w.write(part).expect("write");
        }
        let st = w.finish().expect("finish");
        assert_eq!((st.samples, st.clipped), (20_000, 0));
        let (info, y) = iq::read_capture(&base).expect("read back");
        assert_eq!(info.sample_rate, 15.36e6);
        assert_eq!(
            info.datetime,
            Timestamp::parse_rfc3339("2026-12-01T12:00:00.000000001Z")
        );
        if dt == Datatype::Cf32Le {
            assert_eq!(y, x);
        } else {
            // 32767 per unit written, 32768 per unit read: rounding plus a 1/32768 relative step.
            for (a, b) in x.iter().zip(&y) {
                assert!(
                    (a - b).norm() <= (0.5 * 1.5 + a.norm()) / 32768.0,
                    "{a} vs {b}"
                );
            }
        }
    }
}

/// Reads the whole capture with chunks of at most `max` samples, checking each chunk's bookkeeping.
fn read_chunked(r: &mut CaptureReader, max: usize) -> Vec<Complex32> {
    let mut out = Vec::new();
    let fs = r.info().sample_rate;
    let t0 = r.info().datetime.expect("datetime");
    while let Some(c) = r.next_chunk(max).expect("chunk") {
        assert_eq!(c.first_sample, out.len() as u64);
        assert!(!c.samples.is_empty() && c.samples.len() <= max);
        assert_eq!(
            c.time,
            t0.at_sample(c.first_sample, fs),
            "chunk time at {}",
            c.first_sample
        );
        assert_eq!(c.gap_before, None);
        out.extend_from_slice(&c.samples);
    }
    out
}

#[test]
fn chunked_reads_equal_read_all_for_any_chunk_size_and_after_seek() {
    let dir = tempfile::tempdir().expect("tempdir");
    // Longer than the reader's internal 16 Ki-sample conversion block, and not a multiple of it.
    const N: usize = 40_009;
    let x = signal(N);
    for dt in [
        Datatype::Ci16Le,
        Datatype::Cf32Le,
        Datatype::Cu8,
        Datatype::Cf64Be,
    ] {
        let meta = write_sigmf(
            &dir.path().join(format!("c_{dt}")),
            dt,
            &x,
            basic_meta(dt, 7.68e6),
        );
        let all = iq::open(&meta, None)
            .expect("open")
            .read_all()
            .expect("all");
        for max in [1, 7, 1000, 16_385, N, 1 << 20] {
            let mut r = iq::open(&meta, None).expect("open");
            assert_eq!(read_chunked(&mut r, max), all, "{dt} chunk {max}");
        }
        let mut r = iq::open(&meta, None).expect("open");
        r.next_chunk(100).expect("read").expect("chunk");
        r.seek(5000).expect("seek");
        let c = r.next_chunk(10).expect("read").expect("chunk");
        assert_eq!(c.first_sample, 5000);
        assert_eq!(c.samples, all[5000..5010]);
        r.seek(3).expect("seek back");
        assert_eq!(r.read_all().expect("rest"), all[3..]);
        r.seek(N as u64).expect("seek to end");
        assert!(r.next_chunk(10).expect("end").is_none());
        assert!(r.seek(N as u64 + 1).is_err(), "seek past the end must fail");
    }
}

#[test]
fn chunks_never_span_segments_and_take_their_segment_time() {
    let dir = tempfile::tempdir().expect("tempdir");
    let x = signal(3000);
    let dt = Datatype::Ci16Le;
    // Segment 2 has 10 header bytes before its samples (core:header_bytes).
    let mut bytes = Vec::new();
    encode(dt, &x[..1000], &mut bytes);
    encode(dt, &x[1000..2500], &mut bytes);
    let mut tail = Vec::new();
    encode(dt, &x[2500..], &mut tail);
    bytes.extend_from_slice(&[0xAA; 10]);
    bytes.extend_from_slice(&tail);
    let base = dir.path().join("segs");
    std::fs::write(format!("{}.sigmf-data", base.display()), bytes).expect("data");
    let meta = json!({
        "global": {"core:datatype": "ci16_le", "core:sample_rate": 1.0e6, "core:version": "1.2.0"},
        "captures": [
            {"core:sample_start": 0, "core:frequency": 1.0e9, "core:datetime": "2026-12-01T12:00:00Z"},
            {"core:sample_start": 1000, "core:frequency": 1.1e9, "core:datetime": "2026-12-01T12:00:10Z"},
            {"core:sample_start": 2500, "core:header_bytes": 10, "core:frequency": 1.2e9}
        ],
        "annotations": []
    });
    std::fs::write(format!("{}.sigmf-meta", base.display()), meta.to_string()).expect("meta");
    let mut r = iq::open(&base, None).expect("open");
    assert_eq!(r.info().samples, 3000);
    assert_eq!(r.info().segments.len(), 3);
    assert_eq!(r.info().segments[2].center_frequency, Some(1.2e9));
    let t1 = Timestamp::parse_rfc3339("2026-12-01T12:00:00Z").expect("t");
    let t2 = Timestamp::parse_rfc3339("2026-12-01T12:00:10Z").expect("t");
    let mut got = Vec::new();
    let mut firsts = Vec::new();
    while let Some(c) = r.next_chunk(600).expect("chunk") {
        let end = c.end_sample();
        let spans = |b: u64| c.first_sample < b && end > b;
        assert!(
            !spans(1000) && !spans(2500),
            "chunk {}..{end} spans a segment boundary",
            c.first_sample
        );
        let want = if c.first_sample < 1000 {
            t1.at_sample(c.first_sample, 1e6)
        } else {
            // Segment 3 has no datetime: it continues segment 2's clock.
            t2.at_sample(c.first_sample - 1000, 1e6)
        };
        assert_eq!(c.time, want, "time of chunk at {}", c.first_sample);
        firsts.push(c.first_sample);
        got.extend_from_slice(&c.samples);
    }
    assert_eq!(firsts, [0, 600, 1000, 1600, 2200, 2500]);
    assert_close(dt, &x, &got);
}

/// A stereo WAV with an optional `auxi` chunk before `data`.
fn write_wav(path: &Path, float: bool, fs: u32, x: &[Complex32], auxi: Option<([u16; 8], u32)>) {
    let (fmt_tag, bits): (u16, u16) = if float { (3, 32) } else { (1, 16) };
    let mut data = Vec::new();
    encode(
        if float {
            Datatype::Cf32Le
        } else {
            Datatype::Ci16Le
        },
        x,
        &mut data,
    );
    let block = 2 * bits / 8;
    let mut fmt = Vec::new();
    fmt.extend_from_slice(&fmt_tag.to_le_bytes());
    fmt.extend_from_slice(&2u16.to_le_bytes());
    fmt.extend_from_slice(&fs.to_le_bytes());
    fmt.extend_from_slice(&(fs * u32::from(block)).to_le_bytes());
    fmt.extend_from_slice(&block.to_le_bytes());
    fmt.extend_from_slice(&bits.to_le_bytes());
    let mut body = b"WAVE".to_vec();
    let mut chunk = |id: &[u8], b: &[u8]| {
        body.extend_from_slice(id);
        body.extend_from_slice(&(b.len() as u32).to_le_bytes());
        body.extend_from_slice(b);
        if b.len() % 2 == 1 {
            body.push(0);
        }
    };
    chunk(b"fmt ", &fmt);
    if let Some((st, hz)) = auxi {
        let mut a: Vec<u8> = st
            .iter()
            .chain(st.iter())
            .flat_map(|w| w.to_le_bytes())
            .collect();
        a.extend_from_slice(&hz.to_le_bytes());
        a.resize(164, 0);
        chunk(b"auxi", &a);
    }
    chunk(b"data", &data);
    let mut file = b"RIFF".to_vec();
    file.extend_from_slice(&(body.len() as u32).to_le_bytes());
    file.extend_from_slice(&body);
    std::fs::write(path, file).expect("write wav");
}

#[test]
fn wav_iq_reads_pcm16_and_float_with_auxi_frequency_and_time() {
    let dir = tempfile::tempdir().expect("tempdir");
    let x = signal(4000);
    for float in [false, true] {
        let path = dir.path().join(format!("hdsdr_{float}.wav"));
        let st = [2026u16, 12, 2, 1, 12, 0, 30, 250];
        write_wav(&path, float, 2_400_000, &x, Some((st, 1_815_300_000)));
        let mut r = iq::open(&path, None).expect("open wav");
        let info = r.info().clone();
        assert_eq!(info.samples, 4000);
        assert_eq!(info.sample_rate, 2.4e6);
        assert_eq!(info.center_frequency, Some(1.8153e9));
        let want_t = Timestamp::parse_rfc3339("2026-12-01T12:00:30.25Z").expect("t");
        let t = info.datetime.expect("auxi time");
        assert!(
            t.secs == want_t.secs && (t.frac - want_t.frac).abs() < 1e-9,
            "{t:?}"
        );
        let dt = if float {
            Datatype::Cf32Le
        } else {
            Datatype::Ci16Le
        };
        assert_eq!(info.datatype, dt);
        let all = r.read_all().expect("all");
        assert_close(dt, &x, &all);
        let mut r = iq::open(&path, None).expect("open wav");
        r.seek(1234).expect("seek");
        let c = r.next_chunk(100).expect("chunk").expect("some");
        assert_eq!(c.first_sample, 1234);
        assert_eq!(c.samples, all[1234..1334]);
        assert_eq!(c.time, t.at_sample(1234, 2.4e6));
    }
    // Without auxi: no frequency, no time.
    let path = dir.path().join("plain.wav");
    write_wav(&path, false, 48_000, &x, None);
    let (info, y) = iq::read_capture(&path).expect("plain wav");
    assert_eq!((info.center_frequency, info.datetime), (None, None));
    assert_close(Datatype::Ci16Le, &x, &y);
}

#[test]
fn non_finite_samples_are_zeroed_counted_per_chunk_and_by_scan() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut x = signal(1000);
    x[3] = Complex32::new(f32::NAN, 0.0);
    x[500] = Complex32::new(0.0, f32::INFINITY);
    x[999] = Complex32::new(f32::NEG_INFINITY, f32::NAN);
    for dt in [Datatype::Cf32Le, Datatype::Cf32Be, Datatype::Cf64Le] {
        let meta = write_sigmf(
            &dir.path().join(format!("nan_{dt}")),
            dt,
            &x,
            basic_meta(dt, 1e6),
        );
        let mut r = iq::open(&meta, None).expect("open");
        assert_eq!(r.info().non_finite, None, "not known before a scan");
        assert_eq!(r.scan_non_finite().expect("scan"), 3);
        assert_eq!(r.info().non_finite, Some(3));
        assert_eq!(r.position(), 0, "scan keeps the position");
        let counts: Vec<u64> = std::iter::from_fn(|| r.next_chunk(400).expect("chunk"))
            .map(|c| c.non_finite)
            .collect();
        assert_eq!(counts, [1, 1, 1]);
        let (info, y) = iq::read_capture(&meta).expect("read");
        assert_eq!(info.non_finite, Some(3));
        for k in [3, 500, 999] {
            assert_eq!(y[k], Complex32::new(0.0, 0.0));
        }
        assert_eq!(y[4], x[4]);
    }
}
