//! The secondary synchronisation signal (TS 36.211 section 6.11.2): two interleaved length-31
//! m-sequences chosen by N_ID_1 and scrambled by N_ID_2, swapped between subframes 0 and 5.

use super::numerology::CyclicPrefix;
use super::pss::SYNC_LEN;
use crate::Complex32;

/// Largest N_ID_1 (TS 36.211 section 6.11: 168 groups).
pub const N_ID_1_MAX: u16 = 167;

/// One period of the length-31 m-sequence x(i+5) = x(i + a) + x(i) (+ ...) with x(0..4) = 0,0,0,0,1,
/// mapped to +-1 as 1 - 2x. `taps` lists the offsets added to x(i).
fn m_sequence(taps: &[usize]) -> [i8; 31] {
    let mut x = [0u8; 31];
    x[4] = 1;
    for i in 0..26 {
        let mut b = x[i];
        for &t in taps {
            b ^= x[i + t];
        }
        x[i + 5] = b;
    }
    let mut s = [0i8; 31];
    for (o, &b) in s.iter_mut().zip(&x) {
        *o = 1 - 2 * b as i8;
    }
    s
}

/// The indices m0, m1 of N_ID_1 (TS 36.211 table 6.11.2.1-1, computed by its formula).
pub fn sss_m0_m1(n_id_1: u16) -> (usize, usize) {
    let n1 = usize::from(n_id_1);
    let qp = n1 / 30;
    let q = (n1 + qp * (qp + 1) / 2) / 30;
    let mp = n1 + q * (q + 1) / 2;
    let m0 = mp % 31;
    let m1 = (m0 + mp / 31 + 1) % 31;
    (m0, m1)
}

/// The SSS d(n), n = 0..61, of subframe 0 or 5 (any other value is treated as 0). Values are +-1.
pub fn sss_sequence(n_id_1: u16, n_id_2: u8, subframe: u8) -> [Complex32; SYNC_LEN] {
    let st = m_sequence(&[2]);
    let ct = m_sequence(&[3]);
    let zt = m_sequence(&[1, 2, 4]);
    let (m0, m1) = sss_m0_m1(n_id_1 % (N_ID_1_MAX + 1));
    let n2 = usize::from(n_id_2 % 3);
    let mut d = [Complex32::new(0.0, 0.0); SYNC_LEN];
    for n in 0..31 {
        let s0 = st[(n + m0) % 31];
        let s1 = st[(n + m1) % 31];
        let c0 = ct[(n + n2) % 31];
        let c1 = ct[(n + n2 + 3) % 31];
        let z0 = zt[(n + m0 % 8) % 31];
        let z1 = zt[(n + m1 % 8) % 31];
        let (even, odd) = if subframe == 5 {
            (s1 * c0, s0 * c1 * z1)
        } else {
            (s0 * c0, s1 * c1 * z0)
        };
        d[2 * n] = Complex32::new(f32::from(even), 0.0);
        d[2 * n + 1] = Complex32::new(f32::from(odd), 0.0);
    }
    d
}

/// Symbol index within the slot of the SSS (FDD: the one before the PSS).
pub fn sss_symbol_in_slot(cp: CyclicPrefix) -> usize {
    cp.symbols_per_slot() - 2
}

#[cfg(test)]
mod tests {
    use super::*;

    fn corr(a: &[Complex32], b: &[Complex32]) -> f32 {
        let s: Complex32 = a.iter().zip(b).map(|(x, y)| x * y.conj()).sum();
        s.norm()
    }

    #[test]
    fn m0_m1_match_the_table_rows() {
        // TS 36.211 table 6.11.2.1-1: first, wrap-around and last rows.
        assert_eq!(sss_m0_m1(0), (0, 1));
        assert_eq!(sss_m0_m1(29), (29, 30));
        assert_eq!(sss_m0_m1(30), (0, 2));
        assert_eq!(sss_m0_m1(57), (27, 29));
        assert_eq!(sss_m0_m1(59), (0, 3));
    }

    #[test]
    fn subframes_0_and_5_differ_and_all_pairs_are_distinct() {
        for n2 in 0..3u8 {
            let mut seen = std::collections::HashSet::new();
            for n1 in 0..=N_ID_1_MAX {
                let a = sss_sequence(n1, n2, 0);
                let b = sss_sequence(n1, n2, 5);
                assert!(
                    corr(&a, &b) < 40.0,
                    "n1 {n1} n2 {n2}: subframe 0 and 5 too alike"
                );
                let key = |s: &[Complex32; 62]| s.iter().map(|v| v.re > 0.0).collect::<Vec<_>>();
                assert!(seen.insert(key(&a)), "duplicate sf0 sequence n1 {n1}");
                assert!(seen.insert(key(&b)), "duplicate sf5 sequence n1 {n1}");
            }
        }
    }

    #[test]
    fn values_are_plus_minus_one() {
        let s = sss_sequence(41, 0, 0);
        assert!(s
            .iter()
            .all(|v| (v.re.abs() - 1.0).abs() < 1e-6 && v.im == 0.0));
    }
}
