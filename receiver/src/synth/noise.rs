//! Complex white Gaussian noise for the capture, seeded and reproducible: the hot loop of synthesis.

use crate::Complex32;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use rand_xoshiro::Xoshiro256PlusPlus;

/// Circular complex Gaussian noise of a given total variance E|n|^2.
#[derive(Debug, Clone)]
pub struct Awgn {
    rng: Xoshiro256PlusPlus,
    /// Standard deviation of each of I and Q: sqrt(variance / 2).
    sigma_iq: f32,
}

impl Awgn {
    /// Noise of total complex variance `variance` (= noise power per subcarrier after a unitary FFT).
    pub fn new(variance: f64, seed: u64) -> Self {
        Awgn {
            rng: Xoshiro256PlusPlus::seed_from_u64(seed),
            sigma_iq: (variance / 2.0).sqrt() as f32,
        }
    }

    /// The total complex variance.
    pub fn variance(&self) -> f64 {
        2.0 * f64::from(self.sigma_iq).powi(2)
    }

    /// Adds noise to every sample of `x`.
    pub fn add_to(&mut self, x: &mut [Complex32]) {
        let s = self.sigma_iq;
        for v in x {
            let re: f32 = self.rng.sample(StandardNormal);
            let im: f32 = self.rng.sample(StandardNormal);
            v.re += s * re;
            v.im += s * im;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn variance_is_as_configured() {
        let mut n = Awgn::new(0.25, 7);
        let mut x = vec![Complex32::default(); 200_000];
        n.add_to(&mut x);
        let p: f64 = x.iter().map(|v| f64::from(v.norm_sqr())).sum::<f64>() / x.len() as f64;
        assert!((p / 0.25 - 1.0).abs() < 0.02, "power {p}");
        let mean_re: f64 = x.iter().map(|v| f64::from(v.re)).sum::<f64>() / x.len() as f64;
        assert!(mean_re.abs() < 0.01);
    }
}
