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

/// Decodes `bytes` (normally exactly `out.len()` samples of `dt`) into `out` and returns how many samples
/// were non-finite (they are written as 0). With mismatched lengths, only the whole samples both hold are
/// decoded; the rest of `out` is left as it was. Also what stream sources use on socket bytes.
pub fn decode_into(dt: Datatype, bytes: &[u8], out: &mut [Complex32]) -> u64 {
    // Every sample is two f32 (`Complex32` is repr(C) and Pod): convert the components as one flat run,
    // the shape LLVM vectorises best.
    let flat: &mut [f32] = bytemuck::cast_slice_mut(out);
    match dt {
        Datatype::Ci16Le => components::<2, _>(bytes, flat, |b| {
            f32::from(i16::from_le_bytes(b)) / CI16_FULL_SCALE
        }),
        Datatype::Ci16Be => components::<2, _>(bytes, flat, |b| {
            f32::from(i16::from_be_bytes(b)) / CI16_FULL_SCALE
        }),
        Datatype::Ci8 => {
            components::<1, _>(bytes, flat, |b| f32::from(b[0] as i8) / CI8_FULL_SCALE)
        }
        Datatype::Cu8 => components::<1, _>(bytes, flat, |b| {
            (f32::from(b[0]) - CU8_OFFSET) / CI8_FULL_SCALE
        }),
        Datatype::Cf32Le => components::<4, _>(bytes, flat, f32::from_le_bytes),
        Datatype::Cf32Be => components::<4, _>(bytes, flat, f32::from_be_bytes),
        Datatype::Cf64Le => components::<8, _>(bytes, flat, |b| f64::from_le_bytes(b) as f32),
        Datatype::Cf64Be => components::<8, _>(bytes, flat, |b| f64::from_be_bytes(b) as f32),
    }
    if dt.is_float() {
        let n = out.len().min(bytes.len() / dt.bytes_per_sample());
        sanitize(&mut out[..n])
    } else {
        0
    }
}

/// Converts each `N`-byte component of `bytes` with `conv` into `flat`. Dividing by a power-of-two full
/// scale is exact, so it equals multiplying by its inverse.
#[inline(always)]
fn components<const N: usize, F: Fn([u8; N]) -> f32>(bytes: &[u8], flat: &mut [f32], conv: F) {
    for (o, b) in flat.iter_mut().zip(bytes.chunks_exact(N)) {
        let mut a = [0u8; N];
        a.copy_from_slice(b);
        *o = conv(a);
    }
}

/// Replaces non-finite samples by 0 and returns their count. The count pass is branch-free and runs
/// first; the zeroing pass only runs when there is something to zero, which real captures almost never have.
pub fn sanitize(out: &mut [Complex32]) -> u64 {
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
