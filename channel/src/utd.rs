//! Uniform theory of diffraction on a wedge: the Fresnel transition function and the Kouyoumjian-Pathak
//! coefficients, with the faces' Fresnel coefficients weighting the reflection-boundary terms (Luebbers'
//! extension to lossy wedges), and the terms of Sionna RT's variant, which weights every term.

use num_complex::Complex64;
use std::f64::consts::{FRAC_PI_4, PI, TAU};

/// Below this Fresnel argument z the power series of C(z), S(z) is used, above it the continued fraction
/// of the complementary error function (both converge to 1e-15 there; the series' terms stay below 10).
const SERIES_MAX_Z: f64 = 1.5;

/// Fresnel integrals C(z) = int_0^z cos(pi t^2 / 2) dt and S(z) = int_0^z sin(pi t^2 / 2) dt, z >= 0.
pub fn fresnel_cs(z: f64) -> (f64, f64) {
    if z < SERIES_MAX_Z {
        series(z)
    } else {
        let g = complement(z);
        (0.5 - g.re, 0.5 - g.im)
    }
}

fn series(z: f64) -> (f64, f64) {
    // C = sum (-1)^k (pi/2)^(2k) z^(4k+1) / ((2k)! (4k+1)), S = sum (-1)^k (pi/2)^(2k+1) z^(4k+3) / ((2k+1)! (4k+3)).
    let x = 0.5 * PI * z * z;
    let (mut c, mut s) = (0.0, 0.0);
    // term_m = x^m / m! (times z, sign by m), m = 0, 1, 2, ...: even m feed C, odd m feed S.
    let mut term = 1.0;
    for m in 0..60 {
        if m > 0 {
            term *= x / m as f64;
        }
        let k = m / 2;
        let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
        let v = sign * term * z / (2 * m + 1) as f64;
        if m % 2 == 0 {
            c += v;
        } else {
            s += v;
        }
        if term < 1e-18 {
            break;
        }
    }
    (c, s)
}

/// (1/2 - C(z)) + j (1/2 - S(z)) for z >= SERIES_MAX_Z: `z h exp(j pi z^2 / 2)`, h the even continued fraction
/// of erfc at w = sqrt(pi)/2 (1 - j) z, 1 / (b_0 - 1*2 / (b_1 - 3*4 / (b_2 - ...))), b_k = 1 - j pi z^2 + 4k,
/// evaluated by the modified Lentz method.
fn complement(z: f64) -> Complex64 {
    let h = cf(Complex64::new(1.0, -PI * z * z));
    let x = 0.5 * PI * z * z;
    Complex64::from_polar(z, x) * h
}

/// Relative step at which the continued fraction has converged.
const CF_TOLERANCE: f64 = 1e-15;

/// `z.norm() < r` without the hypot when the squared modulus decides it (the same answer either way:
/// hypot is only called within a few ulps of the boundary).
#[inline]
fn below(z: Complex64, r: f64) -> bool {
    if z.re.abs() >= r || z.im.abs() >= r {
        return false;
    }
    let s = z.norm_sqr();
    let r2 = r * r;
    if r2 > 1e-200 {
        if s < r2 * (1.0 - 1e-12) {
            return true;
        }
        if s > r2 * (1.0 + 1e-12) {
            return false;
        }
    }
    z.norm() < r
}

fn cf(b0: Complex64) -> Complex64 {
    let tiny = 1e-300;
    let mut f = b0;
    let mut c = b0;
    let mut d = Complex64::new(0.0, 0.0);
    for k in 1..300 {
        let a = -((2 * k - 1) * (2 * k)) as f64;
        let b = b0 + 4.0 * k as f64;
        d = b + a * d;
        if below(d, tiny) {
            d = Complex64::new(tiny, 0.0);
        }
        d = 1.0 / d;
        c = b + a / c;
        if below(c, tiny) {
            c = Complex64::new(tiny, 0.0);
        }
        let delta = c * d;
        f *= delta;
        if below(delta - 1.0, CF_TOLERANCE) {
            break;
        }
    }
    1.0 / f
}

/// The UTD transition function F(x) = 2j sqrt(x) exp(jx) int_sqrt(x)^inf exp(-j tau^2) d tau, x >= 0
/// (Kouyoumjian and Pathak 1974, eq. (26)): 0 at x = 0, 1 as x -> infinity.
pub fn transition(x: f64) -> Complex64 {
    let x = x.max(0.0);
    let z = (2.0 * x / PI).sqrt();
    if z >= SERIES_MAX_Z {
        // With t = tau sqrt(2/pi): F = 2j x conj(h) (the complement's phase cancels exp(jx)).
        let h = cf(Complex64::new(1.0, -2.0 * x));
        return Complex64::new(0.0, 2.0 * x) * h.conj();
    }
    let (c, s) = series(z);
    let integral = (PI / 2.0).sqrt() * Complex64::new(0.5 - c, -(0.5 - s));
    Complex64::new(0.0, 2.0 * x.sqrt()) * Complex64::from_polar(1.0, x) * integral
}

/// cot(psi) F(x) with its finite limit where cot diverges and F vanishes together (on a shadow or
/// reflection boundary): sign(sin psi) n sqrt(2 pi kL) exp(j pi / 4).
fn cot_f(psi: f64, x: f64, n: f64, kl: f64) -> Complex64 {
    let (s, c) = psi.sin_cos();
    if s.abs() < 1e-12 {
        let sign = if s < 0.0 { -1.0 } else { 1.0 };
        return Complex64::from_polar(sign * n * (TAU * kl).sqrt(), FRAC_PI_4);
    }
    let g = if x > 1e-12 {
        transition(x) / x.sqrt()
    } else {
        Complex64::from_polar(PI.sqrt(), FRAC_PI_4)
    };
    g * (c * x.max(0.0).sqrt() / s)
}

/// a+-(beta) = 2 cos^2((2 n pi N+- - beta) / 2), N+- the integers nearest to (beta +- pi) / (2 n pi).
fn a_pm(beta: f64, n: f64) -> (f64, f64) {
    let np = ((beta + PI) / (TAU * n)).round();
    let nm = ((beta - PI) / (TAU * n)).round();
    let ap = 2.0 * ((TAU * n * np - beta) / 2.0).cos().powi(2);
    let am = 2.0 * ((TAU * n * nm - beta) / 2.0).cos().powi(2);
    (ap, am)
}

/// The geometry of one diffraction: wedge parameter `n` (exterior angle / pi), angles `phi_p` (source) and
/// `phi` (observer) from the 0-face in [0, n pi], `beta0` the angle between the incident ray and the edge,
/// distances `s_p` (source-edge) and `s` (edge-observer), wavenumber `k`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WedgeGeometry {
    pub n: f64,
    pub phi_p: f64,
    pub phi: f64,
    pub beta0: f64,
    pub s_p: f64,
    pub s: f64,
    pub k: f64,
}

/// The soft (E along the edge's beta-hat) and hard (phi-hat) diffraction coefficients, sqrt(m), with
/// `r0` and `rn` the (soft, hard) reflection coefficients of the 0-face and n-face weighting their
/// reflection-boundary terms ((-1, +1) gives the perfectly conducting wedge of Kouyoumjian-Pathak).
pub fn coefficients(
    g: &WedgeGeometry,
    r0: (Complex64, Complex64),
    rn: (Complex64, Complex64),
) -> (Complex64, Complex64) {
    let (pref, [d1, d2, d3, d4]) = cot_terms(g);
    let ds = pref * (d1 + d2 + r0.0 * d4 + rn.0 * d3);
    let dh = pref * (d1 + d2 + r0.1 * d4 + rn.1 * d3);
    (ds, dh)
}

/// The two combinations Sionna RT's wedge coefficient is built from, `(D1 - D4, D2 - D3)` with the
/// common factor: Sionna weights the first by the 0-face's reflection matrix and the second by the
/// n-face's, every term of both polarisations (Sionna RT 1.x, `RadioMaterial._diffraction_matrix`), where
/// Luebbers' form of [`coefficients`] weights only the reflection-boundary terms D3 and D4.
pub fn sionna_terms(g: &WedgeGeometry) -> (Complex64, Complex64) {
    let (pref, [d1, d2, d3, d4]) = cot_terms(g);
    (pref * (d1 - d4), pref * (d2 - d3))
}

/// The common factor `-exp(-j pi/4) / (2 n sqrt(2 pi k) sin beta0)` and the four cot-F terms of
/// Kouyoumjian-Pathak (without it): D1 and D2 carry the incident shadow boundary, D3 the n-face's
/// reflection boundary (phi + phi' = (2n - 1) pi), D4 the 0-face's.
fn cot_terms(g: &WedgeGeometry) -> (Complex64, [Complex64; 4]) {
    let sb = g.beta0.sin().max(1e-12);
    let l = g.s * g.s_p / (g.s + g.s_p) * sb * sb;
    let kl = g.k * l;
    let dif = g.phi - g.phi_p;
    let sum = g.phi + g.phi_p;
    let (a1, a2) = a_pm(dif, g.n);
    let (a3, a4) = a_pm(sum, g.n);
    let two_n = 2.0 * g.n;
    let d1 = cot_f((PI + dif) / two_n, kl * a1, g.n, kl);
    let d2 = cot_f((PI - dif) / two_n, kl * a2, g.n, kl);
    let d3 = cot_f((PI + sum) / two_n, kl * a3, g.n, kl);
    let d4 = cot_f((PI - sum) / two_n, kl * a4, g.n, kl);
    let pref = -Complex64::from_polar(1.0, -FRAC_PI_4) / (two_n * (TAU * g.k).sqrt() * sb);
    (pref, [d1, d2, d3, d4])
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // Tests may unwrap (project rules).
mod tests {
    use super::*;

    #[test]
    fn fresnel_integrals_match_tables_and_both_branches_agree() {
        // Abramowitz and Stegun Table 7.7.
        for (z, c, s) in [
            (0.5, 0.492_344_2, 0.064_732_4),
            (1.0, 0.779_893_4, 0.438_259_1),
            (2.0, 0.488_253_4, 0.343_415_7),
            (3.0, 0.605_720_8, 0.496_312_9),
            (5.0, 0.563_631_2, 0.499_191_4),
        ] {
            let (gc, gs) = fresnel_cs(z);
            assert!(
                (gc - c).abs() < 2e-7 && (gs - s).abs() < 2e-7,
                "z {z}: {gc} {gs}"
            );
        }
        let (c1, s1) = series(SERIES_MAX_Z);
        let g = complement(SERIES_MAX_Z);
        assert!((c1 - (0.5 - g.re)).abs() < 1e-12 && (s1 - (0.5 - g.im)).abs() < 1e-12);
    }

    #[test]
    fn transition_function_limits() {
        // Small x: sqrt(pi x) exp(j pi / 4); large x: 1 + j / (2x).
        let x = 1e-6;
        let f = transition(x);
        let want = Complex64::from_polar(1.0, FRAC_PI_4)
            * ((PI * x).sqrt() - Complex64::from_polar(2.0 * x, FRAC_PI_4));
        assert!((f - want).norm() < 1e-8, "{f} {want}");
        let x = 200.0;
        let f = transition(x);
        assert!((f - Complex64::new(1.0, 0.5 / x)).norm() < 1e-4, "{f}");
        // Continuous across the branch switch.
        let xs = PI / 2.0 * SERIES_MAX_Z * SERIES_MAX_Z;
        let (lo, hi) = (transition(xs * (1.0 - 1e-9)), transition(xs * (1.0 + 1e-9)));
        assert!((lo - hi).norm() < 1e-7, "{lo} {hi}");
    }

    #[test]
    fn half_plane_field_at_the_shadow_boundary_is_half_the_incident_one() {
        // n = 2 (a half-plane), source at phi' = 60 deg, observer on the shadow boundary phi = 240 deg (+- eps):
        // E_d / E_0 = D sqrt(s' / (s (s + s'))) / s' against the direct 1 / (s + s'): +1/2 in the shadow.
        let k = TAU / 0.15;
        let (s_p, s) = (40.0, 25.0);
        let pec = (Complex64::new(-1.0, 0.0), Complex64::new(1.0, 0.0));
        let rel = |eps: f64| {
            let g = WedgeGeometry {
                n: 2.0,
                phi_p: PI / 3.0,
                phi: PI / 3.0 + PI + eps,
                beta0: PI / 2.0,
                s_p,
                s,
                k,
            };
            let (ds, dh) = coefficients(&g, pec, pec);
            let f = (s_p / (s * (s + s_p))).sqrt() / s_p * (s + s_p);
            (ds * f, dh * f)
        };
        let (shadow, lit) = (rel(1e-7), rel(-1e-7));
        // GO drops by 1 across the boundary; the diffracted field jumps by +1: the total is continuous.
        for (a, b) in [(shadow.0, lit.0), (shadow.1, lit.1)] {
            assert!((a - b - 1.0).norm() < 1e-4, "{a} {b}");
            assert!((a - 0.5).norm() < 0.05, "{a}");
        }
    }
}
