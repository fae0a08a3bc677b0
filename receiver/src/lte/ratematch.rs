//! Rate matching for convolutionally coded channels (TS 36.212 5.1.4.2): a 32-column sub-block
//! interleaver per stream, bit collection, and circular repetition to E bits; and its soft inverse.

/// Columns of the sub-block interleaver (TS 36.212 5.1.4.2.1).
pub const COLUMNS: usize = 32;
/// Inter-column permutation (TS 36.212 table 5.1.4-2).
pub const COLUMN_PERMUTATION: [usize; COLUMNS] = [
    1, 17, 9, 25, 5, 21, 13, 29, 3, 19, 11, 27, 7, 23, 15, 31, 0, 16, 8, 24, 4, 20, 12, 28, 2, 18,
    10, 26, 6, 22, 14, 30,
];

/// For a stream of `d` bits, where each interleaver output position reads from: `Some(i)` = input bit
/// i, `None` = a dummy bit. Length R * 32, R = ceil(d / 32).
fn subblock_map(d: usize) -> Vec<Option<usize>> {
    let rows = d.div_ceil(COLUMNS);
    let dummies = rows * COLUMNS - d;
    let mut out = Vec::with_capacity(rows * COLUMNS);
    for &col in &COLUMN_PERMUTATION {
        for r in 0..rows {
            let y = r * COLUMNS + col;
            out.push(y.checked_sub(dummies));
        }
    }
    out
}

/// For a code of `d` bits per stream, the code bit behind each of the first `e` rate-matched bits:
/// (stream, index). The circular buffer w is the three interleaved streams in turn, dummies skipped.
pub fn rate_match_map(d: usize, e: usize) -> Vec<(usize, usize)> {
    let sub = subblock_map(d);
    let w: Vec<(usize, usize)> = (0..3)
        .flat_map(|s| sub.iter().filter_map(move |p| p.map(|i| (s, i))))
        .collect();
    if w.is_empty() {
        return Vec::new();
    }
    (0..e).map(|k| w[k % w.len()]).collect()
}

/// Rate matches the three streams `d` (equal lengths) to `e` bits.
pub fn rate_match(d: &[Vec<u8>; 3], e: usize) -> Vec<u8> {
    rate_match_map(d[0].len(), e)
        .into_iter()
        .map(|(s, i)| d[s][i])
        .collect()
}

/// Soft inverse: adds each received LLR `llr[j]` (the rate-matched bit `first + j`) onto its code bit,
/// combining repetitions. `acc` holds the three streams of `d` values each and is added to, so segments
/// received separately can be combined.
pub fn derate_match_into(llr: &[f32], first: usize, e: usize, acc: &mut [Vec<f32>; 3]) {
    let map = rate_match_map(acc[0].len(), e);
    for (j, &v) in llr.iter().enumerate() {
        if let Some(&(s, i)) = map.get(first + j) {
            acc[s][i] += v;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interleaver_reads_the_permuted_columns() {
        // D = 40: R = 2, 24 dummies; column 1 of row 0 is a dummy, column 17 of row 0 is a dummy too,
        // row 1 column 1 is y_33 = d_9.
        let m = subblock_map(40);
        assert_eq!(m.len(), 64);
        assert_eq!(m[0], None);
        assert_eq!(m[1], Some(9));
        assert_eq!(m.iter().filter(|x| x.is_none()).count(), 24);
        // Column 25 (fourth read) row 0: y_25 = d_1.
        assert_eq!(m[6], Some(1));
    }

    #[test]
    fn round_trip_recovers_every_bit_with_repetition_gain() {
        let d: [Vec<u8>; 3] =
            std::array::from_fn(|s| (0..40).map(|i| ((i * 3 + s) % 7 < 3) as u8).collect());
        let e = rate_match(&d, 1920);
        assert_eq!(e.len(), 1920);
        let llr: Vec<f32> = e.iter().map(|&b| 1.0 - 2.0 * f32::from(b)).collect();
        let mut acc: [Vec<f32>; 3] = std::array::from_fn(|_| vec![0.0; 40]);
        derate_match_into(&llr, 0, 1920, &mut acc);
        for s in 0..3 {
            for i in 0..40 {
                // 1920 / 120 = 16 repetitions of every bit.
                assert_eq!(acc[s][i], 16.0 * (1.0 - 2.0 * f32::from(d[s][i])));
            }
        }
        // A segment received on its own lands on the same code bits.
        let mut acc2: [Vec<f32>; 3] = std::array::from_fn(|_| vec![0.0; 40]);
        derate_match_into(&llr[480..960], 480, 1920, &mut acc2);
        assert_eq!(acc2[0][0], 4.0 * (1.0 - 2.0 * f32::from(d[0][0])));
    }
}
