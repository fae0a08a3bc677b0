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

/// Maximum-likelihood decoding of a tail-biting code word from soft values: `llr[j][i]` is the
/// log-likelihood ratio of d^(j)_i, positive for bit 0. Runs one Viterbi pass per start state and
/// keeps the best path that ends where it started (exact for tail-biting; 64 x K x 64 steps, cheap at
/// the BCH's K = 40). Returns the bits and the path metric (the correlation of the chosen code word
/// with the soft input; larger is better).
pub fn decode_tail_biting(llr: &[Vec<f32>; 3]) -> (Vec<u8>, f32) {
    let k = llr[0].len();
    if k == 0 {
        return (Vec::new(), 0.0);
    }
    // Branch metric per step and register value (input bit + 6 state bits): sum of +-llr.
    let mut bm = vec![[0f32; 2 * STATES]; k];
    for (i, row) in bm.iter_mut().enumerate() {
        for (reg, m) in row.iter_mut().enumerate() {
            let o = outputs(reg as u8);
            *m = (0..3)
                .map(|j| if o[j] == 0 { llr[j][i] } else { -llr[j][i] })
                .sum();
        }
    }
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
            let (bits, _) = decode_tail_biting(&llr);
            assert_eq!(bits, c);
        }
    }
}
