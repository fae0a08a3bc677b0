//! The primary synchronisation signal (TS 36.211 section 6.11.1): a length-63 Zadoff-Chu sequence with the
//! middle element punctured, one of three roots by N_ID_2, in the last symbol of slots 0 and 10.

use super::numerology::{CyclicPrefix, Numerology};
use crate::Complex32;

/// Length of the PSS and SSS sequences (TS 36.211 6.11.1.1 and 6.11.2.1).
pub const SYNC_LEN: usize = 62;
/// Zadoff-Chu roots u for N_ID_2 = 0, 1, 2 (TS 36.211 table 6.11.1.1-1).
pub const PSS_ROOTS: [u32; 3] = [25, 29, 34];
/// Zero (reserved) subcarriers on each side of the PSS and SSS (TS 36.211 6.11.1.2: n = -5..-1, 62..66).
pub const SYNC_GUARD: usize = 5;

/// The PSS d_u(n), n = 0..61, for N_ID_2 in 0..=2 (values above 2 are taken mod 3). Unit modulus.
pub fn pss_sequence(n_id_2: u8) -> [Complex32; SYNC_LEN] {
    let u = u64::from(PSS_ROOTS[usize::from(n_id_2 % 3)]);
    let mut d = [Complex32::new(0.0, 0.0); SYNC_LEN];
    for (n, v) in d.iter_mut().enumerate() {
        // n(n+1) for the first half, (n+1)(n+2) for the second: the punctured element is n = 31 of the ZC.
        let m = if n < 31 { n as u64 } else { n as u64 + 1 };
        // Reduce u*m*(m+1) mod 126 in integers first: the phase is pi*that/63, exact in f64.
        let e = (u * m * (m + 1)) % 126;
        let ph = -std::f64::consts::PI * e as f64 / 63.0;
        *v = Complex32::new(ph.cos() as f32, ph.sin() as f32);
    }
    d
}

/// The subcarrier k (0 = lowest occupied) that carries element n of the PSS or SSS: k = n - 31 + N_sc/2.
pub fn sync_subcarrier(num: &Numerology, n: usize) -> usize {
    n + num.n_sc() / 2 - 31
}

/// Symbol index within the slot of the PSS (the last one: 6 normal CP, 5 extended).
pub fn pss_symbol_in_slot(cp: CyclicPrefix) -> usize {
    cp.symbols_per_slot() - 1
}

/// Whether subframe `sf` carries the PSS and SSS (FDD: subframes 0 and 5).
pub fn has_sync(sf: u8) -> bool {
    sf == 0 || sf == 5
}

#[cfg(test)]
mod tests {
    use super::*;

    fn corr(a: &[Complex32], b: &[Complex32]) -> f32 {
        let s: Complex32 = a.iter().zip(b).map(|(x, y)| x * y.conj()).sum();
        s.norm()
    }

    /// The PSS in the time domain (64-point IFFT, DC empty), as an acquisition correlator sees it.
    fn time_domain(id: u8) -> Vec<Complex32> {
        use rustfft::FftPlanner;
        let n = 64;
        let d = pss_sequence(id);
        let mut buf = vec![Complex32::new(0.0, 0.0); n];
        for (i, &v) in d.iter().enumerate() {
            let f = i as i64 - 31;
            let f = if f >= 0 { f + 1 } else { f };
            buf[f.rem_euclid(n as i64) as usize] = v;
        }
        FftPlanner::new().plan_fft_inverse(n).process(&mut buf);
        buf
    }

    fn max_cyclic_xcorr(a: &[Complex32], b: &[Complex32]) -> f32 {
        let n = a.len();
        (0..n)
            .map(|lag| {
                let s: Vec<_> = (0..n).map(|i| b[(i + lag) % n]).collect();
                corr(a, &s)
            })
            .fold(0.0, f32::max)
    }

    #[test]
    fn pss_is_unit_modulus_and_the_three_roots_are_distinguishable_at_any_lag() {
        let t: Vec<_> = (0..3).map(time_domain).collect();
        for id in 0..3 {
            let s = pss_sequence(id);
            assert!(s.iter().all(|v| (v.norm() - 1.0).abs() < 1e-6));
        }
        for i in 0..3 {
            let peak = corr(&t[i], &t[i]);
            for j in 0..3 {
                if i != j {
                    let x = max_cyclic_xcorr(&t[i], &t[j]);
                    // ZC roots: cross-correlation about sqrt(63)/62 of the peak; punctured, well under half.
                    assert!(x < 0.5 * peak, "{i} {j}: {x} vs peak {peak}");
                }
            }
        }
    }

    #[test]
    fn pss_time_domain_autocorrelation_has_one_peak() {
        // The 63-point ZC has ideal periodic autocorrelation; with the punctured centre and zero DC the
        // time-domain PSS keeps a single dominant peak, which is what timing acquisition relies on.
        for id in 0..3 {
            let buf = time_domain(id);
            let n = buf.len();
            let peak = corr(&buf, &buf);
            for lag in 1..n {
                let shifted: Vec<_> = (0..n).map(|i| buf[(i + lag) % n]).collect();
                assert!(corr(&buf, &shifted) < 0.25 * peak, "id {id} lag {lag}");
            }
        }
    }

    #[test]
    fn pss_is_centred_around_dc() {
        let num = Numerology::new(6, CyclicPrefix::Normal).expect("standard");
        assert_eq!(sync_subcarrier(&num, 0), 5);
        assert_eq!(sync_subcarrier(&num, 61), 66);
        // Elements 30 and 31 straddle DC.
        assert_eq!(num.subcarrier_freq_index(sync_subcarrier(&num, 30)), -1);
        assert_eq!(num.subcarrier_freq_index(sync_subcarrier(&num, 31)), 1);
    }
}
