//! The rate-1/3 tail-biting convolutional code of TS 36.212 5.1.3.1 (constraint length 7, generators
//! 133, 171, 165 octal) and its maximum-likelihood tail-biting Viterbi decoder.

/// Memory of the encoder (constraint length 7).
pub const MEMORY: usize = 6;
/// Number of trellis states, 2^6.
pub const STATES: usize = 1 << MEMORY;
/// Generator polynomials 133, 171, 165 (octal); bit 6 = g(0) acts on the current input, bit 0 = g(6) on
/// the oldest (TS 36.212 figure 5.1.3-1).
pub const GENERATORS: [u8; 3] = [0o133, 0o171, 0o165];

/// The three output bits for register contents `reg` (bit 6 = current input, bit 5 = previous, ...).
#[inline]
fn outputs(reg: u8) -> [u8; 3] {
    GENERATORS.map(|g| ((reg & g).count_ones() & 1) as u8)
}

/// Encodes `c` (bits, one per byte) with the tail-biting code: the register starts with the last six
/// input bits. Returns the streams d^(0), d^(1), d^(2), each as long as `c`.
pub fn encode(c: &[u8]) -> [Vec<u8>; 3] {
    let k = c.len();
    let mut d = [vec![0u8; k], vec![0u8; k], vec![0u8; k]];
    // s = (c_{k-1} .. c_{k-6}) in bits 5..0 as "previous bits", newest in bit 5.
    let mut s: u8 = 0;
    for i in 0..MEMORY.min(k) {
        s |= (c[k - 1 - i] & 1) << (MEMORY - 1 - i);
    }
    for (i, &b) in c.iter().enumerate() {
        let reg = ((b & 1) << MEMORY) | s;
        let o = outputs(reg);
        for j in 0..3 {
            d[j][i] = o[j];
        }
        s = reg >> 1;
    }
    d
}

/// Extension on each side of the circularly extended block: eight constraint lengths. The textbook five
/// lost 4 of 300 words that ML decodes at a 14% word error rate (test below); eight lose 1.
pub const WRAP_DEPTH: usize = 8 * (MEMORY + 1);

/// Branch metrics per step and register value (input bit in bit 6 + 6 state bits): sum of +-llr.
fn branch_metrics(llr: &[Vec<f32>; 3]) -> Vec<[f32; 2 * STATES]> {
    let mut bm = vec![[0f32; 2 * STATES]; llr[0].len()];
    for (i, row) in bm.iter_mut().enumerate() {
        for (reg, m) in row.iter_mut().enumerate() {
            let o = outputs(reg as u8);
            *m = (0..3)
                .map(|j| if o[j] == 0 { llr[j][i] } else { -llr[j][i] })
                .sum();
        }
    }
    bm
}

/// Fast tail-biting decoding (wrap-around Viterbi by circular extension): one trellis over the block
/// extended by WRAP_DEPTH steps on each side, all start states equally likely, traceback from the best
/// end state; the middle K decisions are kept. About 1/17 of the work of [`decode_tail_biting_ml`] at
/// K = 40 with near-ML performance (the CRC catches the rare difference). `llr[j][i]` is the LLR of
/// d^(j)_i, positive for bit 0. Returns the bits and the final path metric.
pub fn decode_tail_biting(llr: &[Vec<f32>; 3]) -> (Vec<u8>, f32) {
    let k = llr[0].len();
    if k == 0 {
        return (Vec::new(), 0.0);
    }
    let bm = branch_metrics(llr);
    let d = WRAP_DEPTH;
    let total = k + 2 * d;
    let step = |t: usize| (t + k * (d / k + 1) - d) % k;
    let mut surv = vec![[0u8; STATES]; total];
    let mut metric = [0f32; STATES];
    let mut next = [0f32; STATES];
    for (t, sv) in surv.iter_mut().enumerate() {
        let row = &bm[step(t)];
        for (ns, (nm, s_out)) in next.iter_mut().zip(sv.iter_mut()).enumerate() {
            // The two predecessors of ns differ in the bit that left the register.
            let p0 = (ns << 1) & (STATES - 1);
            let p1 = p0 | 1;
            let input = (ns >> (MEMORY - 1)) << MEMORY;
            let m0 = metric[p0] + row[input | p0];
            let m1 = metric[p1] + row[input | p1];
            if m1 > m0 {
                *nm = m1;
                *s_out = 1;
            } else {
                *nm = m0;
                *s_out = 0;
            }
        }
        // Renormalise: metrics only matter relative to each other.
        let top = next.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        for (m, n) in metric.iter_mut().zip(&next) {
            *m = n - top;
        }
    }
    let (mut s, _) = metric
        .iter()
        .enumerate()
        .fold((0usize, f32::NEG_INFINITY), |b, (i, &m)| {
            if m > b.1 {
                (i, m)
            } else {
                b
            }
        });
    let mut bits = vec![0u8; k];
    for t in (0..total).rev() {
        if t >= d && t < d + k {
            bits[step(t)] = ((s >> (MEMORY - 1)) & 1) as u8;
        }
        s = ((s << 1) & (STATES - 1)) | usize::from(surv[t][s]);
    }
    let c = encode(&bits);
    let score: f32 = (0..3)
        .map(|j| {
            c[j].iter()
                .zip(&llr[j])
                .map(|(&b, &l)| if b == 0 { l } else { -l })
                .sum::<f32>()
        })
        .sum();
    (bits, score)
}

/// Maximum-likelihood decoding of a tail-biting code word from soft values: `llr[j][i]` is the
/// log-likelihood ratio of d^(j)_i, positive for bit 0. Runs one Viterbi pass per start state and
/// keeps the best path that ends where it started (exact; 64 x K x 64 steps). The reference for
/// [`decode_tail_biting`]. Returns the bits and the path metric (the correlation of the chosen code word
/// with the soft input; larger is better).
pub fn decode_tail_biting_ml(llr: &[Vec<f32>; 3]) -> (Vec<u8>, f32) {
    let k = llr[0].len();
    if k == 0 {
        return (Vec::new(), 0.0);
    }
    let bm = branch_metrics(llr);
    let mut best = (f32::NEG_INFINITY, 0usize);
    let mut surv = vec![[0u8; STATES]; k];
    let mut metric = [f32::NEG_INFINITY; STATES];
    let mut next = [f32::NEG_INFINITY; STATES];
    let mut best_surv = surv.clone();
    for start in 0..STATES {
        metric.fill(f32::NEG_INFINITY);
        metric[start] = 0.0;
        for i in 0..k {
            next.fill(f32::NEG_INFINITY);
            for (s, &m) in metric.iter().enumerate() {
                if m == f32::NEG_INFINITY {
                    continue;
                }
                for b in 0..2usize {
                    let reg = (b << MEMORY) | s;
                    let ns = reg >> 1;
                    let v = m + bm[i][reg];
                    if v > next[ns] {
                        next[ns] = v;
                        // The bit that leaves the register identifies the predecessor.
                        surv[i][ns] = (s & 1) as u8;
                    }
                }
            }
            std::mem::swap(&mut metric, &mut next);
        }
        if metric[start] > best.0 {
            best = (metric[start], start);
            best_surv.copy_from_slice(&surv);
        }
    }
    // Trace back from the start state (= end state), recovering inputs from the states.
    let mut bits = vec![0u8; k];
    let mut s = best.1;
    for i in (0..k).rev() {
        // State after step i holds the input of step i in bit 5.
        bits[i] = ((s >> (MEMORY - 1)) & 1) as u8;
        let low = usize::from(best_surv[i][s]);
        s = ((s << 1) & (STATES - 1)) | low;
    }
    (bits, best.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tail_biting_encoder_known_structure() {
        // All-ones input: every register holds 1111111, so each output is the parity of the generator.
        let d = encode(&[1u8; 40]);
        for j in 0..3 {
            let p = (GENERATORS[j].count_ones() & 1) as u8;
            assert!(d[j].iter().all(|&x| x == p));
        }
        // A single one at position 0 of an otherwise zero word produces the generator taps in order.
        let mut c = vec![0u8; 40];
        c[0] = 1;
        let d = encode(&c);
        for j in 0..3 {
            for (t, &bit) in d[j].iter().enumerate().take(MEMORY + 1) {
                assert_eq!(bit, (GENERATORS[j] >> (MEMORY - t)) & 1, "g{j} tap {t}");
            }
            assert!(d[j][MEMORY + 1..].iter().all(|&x| x == 0));
        }
        // Wrap-around: a one at the end also affects the first outputs.
        let mut c = vec![0u8; 40];
        c[39] = 1;
        let d = encode(&c);
        assert_eq!(d[0][0], (GENERATORS[0] >> (MEMORY - 1)) & 1);
    }

    #[test]
    fn viterbi_decodes_noiseless_and_corrects_errors() {
        let mut x: u32 = 12345;
        for _ in 0..20 {
            let c: Vec<u8> = (0..40)
                .map(|_| {
                    x = x.wrapping_mul(1_103_515_245).wrapping_add(12345);
                    ((x >> 16) & 1) as u8
                })
                .collect();
            let d = encode(&c);
            let mut llr: [Vec<f32>; 3] =
                std::array::from_fn(|j| d[j].iter().map(|&b| 1.0 - 2.0 * f32::from(b)).collect());
            // Flip 4 well-spread code bits (free distance of this code is 15).
            llr[0][3] = -llr[0][3];
            llr[1][17] = -llr[1][17];
            llr[2][29] = -llr[2][29];
            llr[0][38] = -llr[0][38];
            assert_eq!(decode_tail_biting(&llr).0, c);
            assert_eq!(decode_tail_biting_ml(&llr).0, c);
        }
    }

    #[test]
    fn fast_decoder_agrees_with_ml_on_noisy_words() {
        use rand::{Rng, SeedableRng};
        use rand_distr::StandardNormal;
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(3);
        let (mut lost, mut ml_right, mut fast_right) = (0, 0, 0);
        let n = 300;
        for _ in 0..n {
            let c: Vec<u8> = (0..40).map(|_| rng.gen_range(0..2)).collect();
            let d = encode(&c);
            // Rate 1/3 at Es/N0 = -1 dB per code bit: word errors happen, so disagreements would show.
            let sd = 1.12f32;
            let llr: [Vec<f32>; 3] = std::array::from_fn(|j| {
                d[j].iter()
                    .map(|&b| 1.0 - 2.0 * f32::from(b) + sd * rng.sample::<f32, _>(StandardNormal))
                    .collect()
            });
            let f = decode_tail_biting(&llr).0;
            let m = decode_tail_biting_ml(&llr).0;
            // Words the ML decoder gets right and the fast one does not: the price of the shortcut.
            lost += usize::from(m == c && f != c);
            ml_right += usize::from(m == c);
            fast_right += usize::from(f == c);
        }
        println!("fast {fast_right}, ml {ml_right} of {n} right; lost {lost}");
        assert!(ml_right < n, "noise too weak to test anything");
        assert!(
            lost * 100 <= n,
            "fast decoder lost {lost} of {n} words ML decodes"
        );
    }
}
