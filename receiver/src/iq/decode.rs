//! Sample conversion kernels: raw bytes of one datatype -> `Complex32` normalised to full scale 1.0.
//! The datatype is dispatched once per block; each inner loop is branch-free so the compiler vectorises it.
//!
//! Scaling (documented choice, same as GNU Radio's `ishort_to_complex`/RTL-SDR conventions):
//! ci16 / 32768, ci8 / 128, cu8 (x - 127.5) / 128, so that the most negative code maps to exactly -1.0 and
//! a zero-mean cu8 signal has no DC offset. Float formats are taken as they are; non-finite float samples
//! (NaN, +-Inf, or an f64 beyond the f32 range) are replaced by 0 and counted.

use super::Datatype;
use crate::Complex32;

/// Full scale of a signed 16-bit code: 2^15.
const CI16_FULL_SCALE: f32 = 32768.0;
/// Full scale of an 8-bit code: 2^7.
const CI8_FULL_SCALE: f32 = 128.0;
/// Mid-point of an unsigned 8-bit code (RTL-SDR): codes 0..=255 centre on 127.5.
const CU8_OFFSET: f32 = 127.5;

/// Decodes `bytes` (exactly `out.len()` samples of `dt`) into `out` and returns how many samples were
/// non-finite (they are written as 0).
pub(crate) fn decode_into(dt: Datatype, bytes: &[u8], out: &mut [Complex32]) -> u64 {
    debug_assert_eq!(bytes.len(), out.len() * dt.bytes_per_sample());
    match dt {
        Datatype::Ci16Le => ci16(bytes, out, i16::from_le_bytes),
        Datatype::Ci16Be => ci16(bytes, out, i16::from_be_bytes),
        Datatype::Ci8 => {
            let s = 1.0 / CI8_FULL_SCALE;
            for (o, b) in out.iter_mut().zip(bytes.chunks_exact(2)) {
                *o = Complex32::new(f32::from(b[0] as i8) * s, f32::from(b[1] as i8) * s);
            }
        }
        Datatype::Cu8 => {
            let s = 1.0 / CI8_FULL_SCALE;
            for (o, b) in out.iter_mut().zip(bytes.chunks_exact(2)) {
                *o = Complex32::new(
                    (f32::from(b[0]) - CU8_OFFSET) * s,
                    (f32::from(b[1]) - CU8_OFFSET) * s,
                );
            }
        }
        Datatype::Cf32Le => cf32(bytes, out, f32::from_le_bytes),
        Datatype::Cf32Be => cf32(bytes, out, f32::from_be_bytes),
        Datatype::Cf64Le => cf64(bytes, out, f64::from_le_bytes),
        Datatype::Cf64Be => cf64(bytes, out, f64::from_be_bytes),
    }
    if dt.is_float() {
        sanitize(out)
    } else {
        0
    }
}

#[inline(always)]
fn ci16(bytes: &[u8], out: &mut [Complex32], conv: fn([u8; 2]) -> i16) {
    let s = 1.0 / CI16_FULL_SCALE;
    for (o, b) in out.iter_mut().zip(bytes.chunks_exact(4)) {
        *o = Complex32::new(
            f32::from(conv([b[0], b[1]])) * s,
            f32::from(conv([b[2], b[3]])) * s,
        );
    }
}

#[inline(always)]
fn cf32(bytes: &[u8], out: &mut [Complex32], conv: fn([u8; 4]) -> f32) {
    for (o, b) in out.iter_mut().zip(bytes.chunks_exact(8)) {
        *o = Complex32::new(
            conv([b[0], b[1], b[2], b[3]]),
            conv([b[4], b[5], b[6], b[7]]),
        );
    }
}

#[inline(always)]
fn cf64(bytes: &[u8], out: &mut [Complex32], conv: fn([u8; 8]) -> f64) {
    for (o, b) in out.iter_mut().zip(bytes.chunks_exact(16)) {
        let mut re = [0u8; 8];
        let mut im = [0u8; 8];
        re.copy_from_slice(&b[..8]);
        im.copy_from_slice(&b[8..]);
        *o = Complex32::new(conv(re) as f32, conv(im) as f32);
    }
}

/// Replaces non-finite samples by 0 and returns their count. The count pass is branch-free and runs
/// first; the zeroing pass only runs when there is something to zero, which real captures almost never have.
pub(crate) fn sanitize(out: &mut [Complex32]) -> u64 {
    let bad = out
        .iter()
        .map(|c| u64::from(!(c.re.is_finite() & c.im.is_finite())))
        .sum::<u64>();
    if bad > 0 {
        for c in out.iter_mut() {
            if !(c.re.is_finite() && c.im.is_finite()) {
                *c = Complex32::new(0.0, 0.0);
            }
        }
    }
    bad
}

/// Encodes `x` into `dt`'s byte layout (the inverse of `decode_into` for in-range values); used by tests
/// and tools that write files of every datatype. Integer formats round to nearest and saturate.
pub fn encode(dt: Datatype, x: &[Complex32], out: &mut Vec<u8>) {
    out.reserve(x.len() * dt.bytes_per_sample());
    let q16 = |v: f32| (v * CI16_FULL_SCALE).round().clamp(-32768.0, 32767.0) as i16;
    let q8 = |v: f32| (v * CI8_FULL_SCALE).round().clamp(-128.0, 127.0) as i8;
    let qu8 = |v: f32| (v * CI8_FULL_SCALE + CU8_OFFSET).round().clamp(0.0, 255.0) as u8;
    for c in x {
        match dt {
            Datatype::Cf32Le => {
                out.extend_from_slice(&c.re.to_le_bytes());
                out.extend_from_slice(&c.im.to_le_bytes());
            }
            Datatype::Cf32Be => {
                out.extend_from_slice(&c.re.to_be_bytes());
                out.extend_from_slice(&c.im.to_be_bytes());
            }
            Datatype::Cf64Le => {
                out.extend_from_slice(&f64::from(c.re).to_le_bytes());
                out.extend_from_slice(&f64::from(c.im).to_le_bytes());
            }
            Datatype::Cf64Be => {
                out.extend_from_slice(&f64::from(c.re).to_be_bytes());
                out.extend_from_slice(&f64::from(c.im).to_be_bytes());
            }
            Datatype::Ci16Le => {
                out.extend_from_slice(&q16(c.re).to_le_bytes());
                out.extend_from_slice(&q16(c.im).to_le_bytes());
            }
            Datatype::Ci16Be => {
                out.extend_from_slice(&q16(c.re).to_be_bytes());
                out.extend_from_slice(&q16(c.im).to_be_bytes());
            }
            Datatype::Ci8 => {
                out.push(q8(c.re) as u8);
                out.push(q8(c.im) as u8);
            }
            Datatype::Cu8 => {
                out.push(qu8(c.re));
                out.push(qu8(c.im));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::iq::datatype::ALL_DATATYPES;

    #[test]
    fn integer_scaling_hits_full_scale_exactly() {
        let mut out = [Complex32::new(9.0, 9.0); 1];
        decode_into(Datatype::Ci16Le, &[0x00, 0x80, 0xff, 0x7f], &mut out);
        assert_eq!(out[0], Complex32::new(-1.0, 32767.0 / 32768.0));
        decode_into(Datatype::Ci8, &[0x80, 0x40], &mut out);
        assert_eq!(out[0], Complex32::new(-1.0, 0.5));
        decode_into(Datatype::Cu8, &[0, 255], &mut out);
        assert_eq!(out[0], Complex32::new(-127.5 / 128.0, 127.5 / 128.0));
    }

    #[test]
    fn every_datatype_decodes_what_encode_wrote() {
        let x: Vec<Complex32> = (0..50)
            .map(|k| {
                Complex32::new(
                    (k as f32 * 0.37).sin() * 0.9,
                    (k as f32 * 0.11).cos() * -0.8,
                )
            })
            .collect();
        for dt in ALL_DATATYPES {
            let mut bytes = Vec::new();
            encode(dt, &x, &mut bytes);
            let mut y = vec![Complex32::new(0.0, 0.0); x.len()];
            assert_eq!(decode_into(dt, &bytes, &mut y), 0);
            let tol = if dt.is_float() {
                0.0
            } else {
                0.51 / if dt.bytes_per_sample() == 4 {
                    32768.0
                } else {
                    128.0
                }
            };
            for (a, b) in x.iter().zip(&y) {
                assert!(
                    (a - b).norm() <= tol * 1.5 + f32::EPSILON,
                    "{dt}: {a} vs {b}"
                );
            }
        }
    }

    #[test]
    fn non_finite_floats_become_zero_and_are_counted() {
        let x = [
            Complex32::new(f32::NAN, 1.0),
            Complex32::new(0.5, 0.25),
            Complex32::new(1.0, f32::INFINITY),
            Complex32::new(f32::NEG_INFINITY, f32::NAN),
        ];
        for dt in [
            Datatype::Cf32Le,
            Datatype::Cf32Be,
            Datatype::Cf64Le,
            Datatype::Cf64Be,
        ] {
            let mut bytes = Vec::new();
            encode(dt, &x, &mut bytes);
            let mut y = vec![Complex32::new(7.0, 7.0); x.len()];
            assert_eq!(decode_into(dt, &bytes, &mut y), 3, "{dt}");
            assert_eq!(y[0], Complex32::new(0.0, 0.0));
            assert_eq!(y[1], Complex32::new(0.5, 0.25));
            assert_eq!(y[2], Complex32::new(0.0, 0.0));
            assert_eq!(y[3], Complex32::new(0.0, 0.0));
        }
    }
}
