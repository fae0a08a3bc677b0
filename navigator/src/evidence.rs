//! Re-admission evidence: each flagged tower's innovation difference against the towers the table does not
//! flag, averaged over its current run of flagged epochs, so the consistency check weighs a run, not one epoch.

/// Time constant of the average, s. One noisy epoch must not decide (the difference of two differential
/// pseudoranges has a sigma of 4.5 m under the paper's R, beside a b_max of 4 m), and the average must
/// still follow a bias that comes and goes with the UAV's place: at 5-10 m/s a UAV crosses a flagged
/// stretch's 3-sigma edge (a few metres) in about a second. At 10 Hz this averages about 19 epochs'
/// worth of noise variance (an exponential average's effective count, (1 + a) / (1 - a)).
pub const EVIDENCE_TAU_S: f64 = 1.0;

/// Least weight (effective epochs, each new one counting 1 and older ones decaying with
/// [`EVIDENCE_TAU_S`]) before the average speaks: three epochs, 0.3 s at 10 Hz. Below it the
/// instantaneous test decides.
pub const MIN_EVIDENCE_WEIGHT: f64 = 3.0;

/// The running averages, one per tower seen.
#[derive(Debug, Clone, Default)]
pub struct Evidence {
    towers: Vec<Average>,
}

#[derive(Debug, Clone, Copy)]
struct Average {
    pci: u16,
    t_s: f64,
    weight: f64,
    /// The sum of the squared weights: the average's variance is the noise's times this over weight^2.
    weight2: f64,
    mean_m: f64,
    /// The weighted sum of squared deviations from the mean, m^2 (West's incremental form).
    spread_m2: f64,
}

impl Average {
    fn decay(&self, t_s: f64) -> f64 {
        (-(t_s - self.t_s).max(0.0) / EVIDENCE_TAU_S).exp()
    }
}

impl Evidence {
    /// Adds tower `pci`'s difference `d_m` (m) at `t_s`; non-finite values are not evidence.
    pub fn observe(&mut self, pci: u16, t_s: f64, d_m: f64) {
        if !(d_m.is_finite() && t_s.is_finite()) {
            return;
        }
        match self.towers.iter_mut().find(|a| a.pci == pci) {
            Some(a) => {
                let k = a.decay(t_s);
                a.weight = a.weight * k + 1.0;
                a.weight2 = a.weight2 * k * k + 1.0;
                let before = a.mean_m;
                a.mean_m += (d_m - a.mean_m) / a.weight;
                a.spread_m2 = a.spread_m2 * k + (d_m - before) * (d_m - a.mean_m);
                a.t_s = a.t_s.max(t_s);
            }
            None => self.towers.push(Average {
                pci,
                t_s,
                weight: 1.0,
                weight2: 1.0,
                mean_m: d_m,
                spread_m2: 0.0,
            }),
        }
    }

    /// Forgets tower `pci`'s history: the table no longer flags it, and what it showed while clean must
    /// not vouch for it when it is flagged again (at a flagged stretch's start the bias begins with the flag).
    pub fn forget(&mut self, pci: u16) {
        self.towers.retain(|a| a.pci != pci);
    }

    /// Tower `pci`'s average at `t_s` and its standard error, m, when its weight then is at least
    /// [`MIN_EVIDENCE_WEIGHT`]. The error comes from the differences' own spread (the scatter of the
    /// measurements and of the position's share in them), not from the filter's R: a replay's
    /// measurements may be far quieter than the paper's 10 m^2, a weak cell's noisier.
    pub fn mean_m(&self, pci: u16, t_s: f64) -> Option<(f64, f64)> {
        let a = self.towers.iter().find(|a| a.pci == pci)?;
        let k = a.decay(t_s);
        let (w, w2) = (a.weight * k, a.weight2 * k * k);
        if w < MIN_EVIDENCE_WEIGHT {
            return None;
        }
        // The spread's unbiased estimate for reliability weights, then the mean's variance.
        let var = a.spread_m2 * k / (w - w2 / w);
        Some((a.mean_m, (var.max(0.0) * w2).sqrt() / w))
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // Tests may unwrap (project rules).
mod tests {
    use super::*;

    #[test]
    fn speaks_only_with_enough_recent_epochs_and_follows_a_step() {
        let mut e = Evidence::default();
        e.observe(7, 0.0, 1.0);
        e.observe(7, 0.1, 1.0);
        assert_eq!(e.mean_m(7, 0.1), None, "two epochs are not enough");
        for k in 2..30 {
            e.observe(7, 0.1 * k as f64, 1.0);
        }
        let (m, se) = e.mean_m(7, 2.9).unwrap();
        assert!((m - 1.0).abs() < 1e-12);
        assert!(se.abs() < 1e-12, "no spread, no error: {se}");
        // A +8 m step: after a second the average has taken most of it.
        for k in 30..40 {
            e.observe(7, 0.1 * k as f64, 9.0);
        }
        let m = e.mean_m(7, 3.9).unwrap().0;
        assert!(m > 5.0 && m < 9.0, "{m}");
        // Ten seconds of silence: the history no longer speaks.
        assert_eq!(e.mean_m(7, 14.0), None);
        assert_eq!(e.mean_m(8, 3.9), None, "an unseen tower has no evidence");
        e.observe(7, 14.1, 1.0);
        e.forget(7);
        assert_eq!(e.mean_m(7, 14.1), None, "a forgotten tower has no evidence");
    }

    #[test]
    fn the_standard_error_follows_the_spread_and_the_averaged_count() {
        // Alternating +-2 m: a spread of 2 m; at 10 Hz and a 1 s time constant the average holds
        // about (1 + a) / (1 - a) = 20 epochs' worth, a standard error near 2 / sqrt(20) = 0.45 m.
        let mut e = Evidence::default();
        for k in 0..100 {
            e.observe(1, 0.1 * k as f64, if k % 2 == 0 { 2.0 } else { -2.0 });
        }
        let (m, se) = e.mean_m(1, 9.9).unwrap();
        assert!(m.abs() < 0.2, "{m}");
        let a = (-0.1f64).exp();
        let expected = 2.0 * ((1.0 - a) / (1.0 + a)).sqrt();
        assert!((se - expected).abs() < 0.1 * expected, "{se} vs {expected}");
    }

    #[test]
    fn non_finite_differences_are_not_evidence() {
        let mut e = Evidence::default();
        for k in 0..10 {
            e.observe(3, 0.1 * k as f64, f64::NAN);
        }
        assert_eq!(e.mean_m(3, 1.0), None);
    }
}
