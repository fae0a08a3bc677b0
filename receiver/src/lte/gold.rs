//! The length-31 Gold pseudo-random sequence of TS 36.211 section 7.2, generated 28 bits per step.
//! It scrambles the PBCH and makes the CRS; both call it often, so it runs word-parallel, not bit by bit.

/// The sequence is read from this offset on, to decorrelate nearby seeds (TS 36.211 section 7.2, N_c).
pub const GOLD_NC: usize = 1600;

/// Bits per word-parallel step: the recursions x(n+31) = f(x(n), .., x(n+3)) produce up to 28 new bits
/// at once before a new bit depends on another new one.
const STEP: u32 = 28;
const MASK31: u32 = (1 << 31) - 1;

/// A running Gold sequence c(n) with n counted from GOLD_NC, as 36.211 defines it.
#[derive(Debug, Clone)]
pub struct Gold {
    /// x1(n..n+30) in bits 0..30.
    x1: u32,
    /// x2(n..n+30) in bits 0..30.
    x2: u32,
}

impl Gold {
    /// The sequence for initial value `c_init` (only its 31 low bits are used, as 36.211 specifies).
    pub fn new(c_init: u32) -> Self {
        let mut g = Gold {
            x1: 1,
            x2: c_init & MASK31,
        };
        let mut left = GOLD_NC as u32;
        while left > 0 {
            let k = left.min(STEP);
            g.step(k);
            left -= k;
        }
        g
    }

    /// Advances both registers by `k <= 28` bits and returns the k output bits c(n..n+k), LSB first.
    #[inline]
    fn step(&mut self, k: u32) -> u32 {
        debug_assert!((1..=STEP).contains(&k));
        let m = (1u32 << k) - 1;
        let out = (self.x1 ^ self.x2) & m;
        let n1 = ((self.x1 >> 3) ^ self.x1) & m;
        let n2 = ((self.x2 >> 3) ^ (self.x2 >> 2) ^ (self.x2 >> 1) ^ self.x2) & m;
        self.x1 = (self.x1 >> k) | (n1 << (31 - k));
        self.x2 = (self.x2 >> k) | (n2 << (31 - k));
        out
    }

    /// The next `k <= 28` bits, LSB first (bit i of the result is c(n+i)).
    pub fn next_bits(&mut self, k: u32) -> u32 {
        if k == 0 {
            return 0;
        }
        self.step(k.min(STEP))
    }

    /// Skips `n` bits of the sequence.
    pub fn skip(&mut self, mut n: usize) {
        while n > 0 {
            let k = n.min(STEP as usize);
            self.step(k as u32);
            n -= k;
        }
    }

    /// Fills `out` with the next bits of the sequence, one bit (0 or 1) per byte.
    pub fn fill_bits(&mut self, out: &mut [u8]) {
        for chunk in out.chunks_mut(STEP as usize) {
            let w = self.step(chunk.len() as u32);
            for (i, b) in chunk.iter_mut().enumerate() {
                *b = ((w >> i) & 1) as u8;
            }
        }
    }
}

/// The first `n` bits of the sequence for `c_init`, one per byte.
pub fn gold_bits(c_init: u32, n: usize) -> Vec<u8> {
    let mut v = vec![0u8; n];
    Gold::new(c_init).fill_bits(&mut v);
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The recursion exactly as written in TS 36.211 section 7.2, one bit at a time.
    fn reference(c_init: u32, n: usize) -> Vec<u8> {
        let total = GOLD_NC + n + 31;
        let mut x1 = vec![0u8; total];
        let mut x2 = vec![0u8; total];
        x1[0] = 1;
        for (i, x) in x2.iter_mut().enumerate().take(31) {
            *x = ((c_init >> i) & 1) as u8;
        }
        for i in 0..total - 31 {
            x1[i + 31] = x1[i + 3] ^ x1[i];
            x2[i + 31] = x2[i + 3] ^ x2[i + 2] ^ x2[i + 1] ^ x2[i];
        }
        (0..n).map(|i| x1[i + GOLD_NC] ^ x2[i + GOLD_NC]).collect()
    }

    #[test]
    fn word_parallel_matches_the_bitwise_recursion() {
        for c_init in [
            0u32,
            1,
            150,
            0x7FFF_FFFF,
            123_456_789,
            2_u32.pow(10) * 15 * 247 + 247,
        ] {
            assert_eq!(
                gold_bits(c_init, 1000),
                reference(c_init, 1000),
                "c_init {c_init}"
            );
        }
    }

    #[test]
    fn skip_and_next_bits_agree_with_fill() {
        let all = gold_bits(333, 200);
        let mut g = Gold::new(333);
        g.skip(37);
        let w = g.next_bits(20);
        for i in 0..20 {
            assert_eq!(((w >> i) & 1) as u8, all[37 + i]);
        }
    }

    /// The sum of two m-sequences of period 2^31 - 1 must be balanced: a register fault (wrong tap, lost
    /// bit between words) shows up as a skew or a short period.
    #[test]
    fn sequence_is_balanced() {
        let b = gold_bits(0x5A5A5, 100_000);
        let ones: usize = b.iter().map(|&x| x as usize).sum();
        assert!(
            (ones as f64 / 1e5 - 0.5).abs() < 0.01,
            "ones fraction {}",
            ones as f64 / 1e5
        );
    }
}
