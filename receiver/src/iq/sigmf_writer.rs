//! Writing SigMF recordings (`NAME.sigmf-data` + `NAME.sigmf-meta`, SigMF 1.2.0) as cf32_le or ci16_le.
//! Samples stream to the data file in constant memory; the metadata is written by `finish`.

use super::Datatype;
use crate::time::Timestamp;
use crate::{Complex32, Error, Result};
use serde_json::json;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// ci16 code of full scale 1.0 times `scale`: 2^15 - 1, the largest code symmetric about zero.
const CI16_WRITE_FULL_SCALE: f32 = 32767.0;
/// SigMF version written into `core:version`.
const SIGMF_VERSION: &str = "1.2.0";

/// How to write a recording.
#[derive(Debug, Clone, PartialEq)]
pub struct SigmfWriterOptions {
    /// `Datatype::Cf32Le` or `Datatype::Ci16Le`.
    pub datatype: Datatype,
    /// Samples per second (> 0).
    pub sample_rate: f64,
    /// `core:frequency` of the one capture segment, Hz.
    pub center_frequency: Option<f64>,
    /// `core:datetime` of sample 0.
    pub datetime: Option<Timestamp>,
    /// `core:description`.
    pub description: Option<String>,
    /// ci16 only: a sample of magnitude 1.0 per component is written as `scale * 32767`; values beyond
    /// the ci16 range saturate and are counted in `WriteStats::clipped`. Ignored for cf32.
    pub scale: f32,
}

impl SigmfWriterOptions {
    /// Options with no frequency, time or description and `scale` 1.0.
    pub fn new(datatype: Datatype, sample_rate: f64) -> Self {
        SigmfWriterOptions {
            datatype,
            sample_rate,
            center_frequency: None,
            datetime: None,
            description: None,
            scale: 1.0,
        }
    }
}

/// What `SigmfWriter::finish` reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct WriteStats {
    /// Samples written.
    pub samples: u64,
    /// ci16: samples with a component beyond full scale (saturated). Always 0 for cf32.
    pub clipped: u64,
    /// ci16: NaN/Inf samples written as 0. (cf32 writes them as they are.)
    pub non_finite: u64,
}

/// A SigMF recording being written.
#[derive(Debug)]
pub struct SigmfWriter {
    opts: SigmfWriterOptions,
    data_path: PathBuf,
    meta_path: PathBuf,
    out: BufWriter<File>,
    buf: Vec<u8>,
    stats: WriteStats,
}

impl SigmfWriter {
    /// Creates `base.sigmf-data` (truncating any old one); `base.sigmf-meta` is written by `finish`.
    /// `base` is the name without extension; a trailing `.sigmf-data`/`.sigmf-meta` is stripped.
    pub fn create(base: &Path, opts: SigmfWriterOptions) -> Result<Self> {
        if !matches!(opts.datatype, Datatype::Cf32Le | Datatype::Ci16Le) {
            return Err(Error::invalid(
                "datatype",
                format!(
                    "SigMF writer writes cf32_le or ci16_le, not {}",
                    opts.datatype
                ),
            ));
        }
        if !(opts.sample_rate.is_finite() && opts.sample_rate > 0.0) {
            return Err(Error::invalid(
                "sample rate",
                format!("{} must be > 0", opts.sample_rate),
            ));
        }
        if !(opts.scale.is_finite() && opts.scale > 0.0) {
            return Err(Error::invalid(
                "scale",
                format!("{} must be > 0", opts.scale),
            ));
        }
        if let Some(f) = opts.center_frequency {
            if !f.is_finite() {
                return Err(Error::invalid(
                    "center frequency",
                    format!("{f} is not finite"),
                ));
            }
        }
        let base = strip_sigmf_ext(base);
        let data_path = with_suffix(&base, ".sigmf-data");
        let meta_path = with_suffix(&base, ".sigmf-meta");
        let file = File::create(&data_path).map_err(|e| Error::io(&data_path, e))?;
        Ok(SigmfWriter {
            opts,
            data_path,
            meta_path,
            out: BufWriter::with_capacity(1 << 20, file),
            buf: Vec::new(),
            stats: WriteStats::default(),
        })
    }

    /// Appends samples.
    pub fn write(&mut self, x: &[Complex32]) -> Result<()> {
        self.buf.clear();
        match self.opts.datatype {
            Datatype::Ci16Le => {
                let k = self.opts.scale * CI16_WRITE_FULL_SCALE;
                let (mut clipped, mut bad) = (0u64, 0u64);
                self.buf.reserve(x.len() * 4);
                for c in x {
                    let (re, im) = (c.re * k, c.im * k);
                    let finite = re.is_finite() && im.is_finite();
                    bad += u64::from(!finite);
                    let over = finite && (re.abs() > 32767.5 || im.abs() > 32767.5);
                    clipped += u64::from(over);
                    let q = |v: f32| {
                        if v.is_finite() {
                            v.round().clamp(-32768.0, 32767.0) as i16
                        } else {
                            0
                        }
                    };
                    let (qr, qi) = if finite { (q(re), q(im)) } else { (0, 0) };
                    self.buf.extend_from_slice(&qr.to_le_bytes());
                    self.buf.extend_from_slice(&qi.to_le_bytes());
                }
                self.stats.clipped += clipped;
                self.stats.non_finite += bad;
            }
            // Cf32Le (the only other datatype `create` accepts).
            _ => {
                self.buf.reserve(x.len() * 8);
                for c in x {
                    self.buf.extend_from_slice(&c.re.to_le_bytes());
                    self.buf.extend_from_slice(&c.im.to_le_bytes());
                }
            }
        }
        self.out
            .write_all(&self.buf)
            .map_err(|e| Error::io(&self.data_path, e))?;
        self.stats.samples += x.len() as u64;
        Ok(())
    }

    /// Flushes the data and writes the metadata.
    pub fn finish(mut self) -> Result<WriteStats> {
        self.out
            .flush()
            .map_err(|e| Error::io(&self.data_path, e))?;
        let mut global = json!({
            "core:datatype": self.opts.datatype.sigmf_name(),
            "core:sample_rate": self.opts.sample_rate,
            "core:version": SIGMF_VERSION,
            "core:recorder": concat!("cellnav ", env!("CARGO_PKG_VERSION")),
        });
        if let Some(d) = &self.opts.description {
            global["core:description"] = json!(d);
        }
        let mut capture = json!({ "core:sample_start": 0 });
        if let Some(f) = self.opts.center_frequency {
            capture["core:frequency"] = json!(f);
        }
        if let Some(t) = self.opts.datetime {
            capture["core:datetime"] = json!(t.to_rfc3339());
        }
        let meta = json!({ "global": global, "captures": [capture], "annotations": [] });
        let text = serde_json::to_string_pretty(&meta)
            .map_err(|e| Error::format(&self.meta_path, e.to_string()))?;
        std::fs::write(&self.meta_path, text + "\n").map_err(|e| Error::io(&self.meta_path, e))?;
        Ok(self.stats)
    }

    /// The data file being written.
    pub fn data_path(&self) -> &Path {
        &self.data_path
    }

    /// The metadata file `finish` writes.
    pub fn meta_path(&self) -> &Path {
        &self.meta_path
    }
}

/// `NAME.sigmf-data`/`NAME.sigmf-meta` -> `NAME`; anything else unchanged.
pub(crate) fn strip_sigmf_ext(p: &Path) -> PathBuf {
    let Some(s) = p.to_str() else {
        return p.to_path_buf();
    };
    for ext in [".sigmf-data", ".sigmf-meta"] {
        if let Some(stem) = s.strip_suffix(ext) {
            return PathBuf::from(stem);
        }
    }
    p.to_path_buf()
}

/// `NAME` + `suffix` (appended, unlike `with_extension`, which would eat a dot in NAME).
pub(crate) fn with_suffix(p: &Path, suffix: &str) -> PathBuf {
    let mut s = p.as_os_str().to_os_string();
    s.push(suffix);
    PathBuf::from(s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::iq::read_capture;

    fn tone(n: usize, amp: f32) -> Vec<Complex32> {
        (0..n)
            .map(|k| Complex32::from_polar(amp, k as f32 * 0.013))
            .collect()
    }

    #[test]
    fn cf32_round_trip_is_exact_with_meta() {
        let dir = tempfile::tempdir().expect("tempdir");
        let base = dir.path().join("cap.v1");
        let x = tone(10_000, 0.7);
        let mut opts = SigmfWriterOptions::new(Datatype::Cf32Le, 1.92e6);
        opts.center_frequency = Some(1.955e9);
        opts.datetime = Timestamp::parse_rfc3339("2026-12-01T12:00:00.125Z");
        opts.description = Some("test".into());
        let mut w = SigmfWriter::create(&base, opts).expect("create");
        w.write(&x[..3000]).expect("write");
        w.write(&x[3000..]).expect("write");
        let st = w.finish().expect("finish");
        assert_eq!(st.samples, 10_000);
        let (info, y) = read_capture(&with_suffix(&base, ".sigmf-meta")).expect("read");
        assert_eq!(y, x);
        assert_eq!(info.datatype, Datatype::Cf32Le);
        assert_eq!(info.sample_rate, 1.92e6);
        assert_eq!(info.center_frequency, Some(1.955e9));
        assert_eq!(info.datetime, opts_time());
        assert_eq!(info.samples, 10_000);
        assert_eq!(info.non_finite, Some(0));
    }

    fn opts_time() -> Option<Timestamp> {
        Timestamp::parse_rfc3339("2026-12-01T12:00:00.125Z")
    }

    #[test]
    fn ci16_round_trip_within_one_code_and_counts_clipping() {
        let dir = tempfile::tempdir().expect("tempdir");
        let base = dir.path().join("cap");
        let mut x = tone(5000, 0.9);
        x[10] = Complex32::new(1.5, 0.0);
        x[11] = Complex32::new(0.0, -2.0);
        let mut w = SigmfWriter::create(&base, SigmfWriterOptions::new(Datatype::Ci16Le, 7.68e6))
            .expect("create");
        w.write(&x).expect("write");
        let st = w.finish().expect("finish");
        assert_eq!(st.clipped, 2);
        // Reading a NAME with a sibling NAME.sigmf-meta works too.
        let (info, y) = read_capture(&base).expect("read");
        assert_eq!(info.datatype, Datatype::Ci16Le);
        assert_eq!(y.len(), x.len());
        for (k, (a, b)) in x.iter().zip(&y).enumerate() {
            if k == 10 || k == 11 {
                continue;
            }
            // Written at 32767 per unit, read at 32768 per unit: half a code of rounding plus the
            // 1/32768 relative scale difference.
            let tol = (0.5 + a.norm()) / 32768.0 * std::f32::consts::SQRT_2;
            assert!((a - b).norm() <= tol, "sample {k}: {a} vs {b}");
        }
        assert!((y[10].re - 32767.0 / 32768.0).abs() < 1e-7);
        assert!((y[11].im + 1.0).abs() < 1e-7);
    }

    #[test]
    fn writer_rejects_bad_options() {
        let dir = tempfile::tempdir().expect("tempdir");
        let base = dir.path().join("x");
        assert!(SigmfWriter::create(&base, SigmfWriterOptions::new(Datatype::Ci8, 1e6)).is_err());
        assert!(
            SigmfWriter::create(&base, SigmfWriterOptions::new(Datatype::Cf32Le, 0.0)).is_err()
        );
        let mut o = SigmfWriterOptions::new(Datatype::Ci16Le, 1e6);
        o.scale = f32::NAN;
        assert!(SigmfWriter::create(&base, o).is_err());
    }
}
