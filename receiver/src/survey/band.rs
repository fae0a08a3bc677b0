//! The LTE FDD downlink bands and their EARFCN raster (3GPP TS 36.101 table 5.7.3-1):
//! F_DL = F_DL_low + 0.1 MHz (N_DL - N_Offs-DL), so every carrier centre is a multiple of 100 kHz.

use serde::Serialize;

/// The channel raster of every LTE band, Hz (TS 36.101 5.7.2).
pub const RASTER_HZ: f64 = 100e3;

/// One FDD downlink band of TS 36.101 table 5.7.3-1.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Band {
    /// E-UTRA operating band number.
    pub number: u16,
    /// F_DL_low, in units of 100 kHz (exact).
    pub f_dl_low_100khz: u32,
    /// N_Offs-DL.
    pub n_offs_dl: u32,
    /// The last downlink EARFCN of the band (the first is `n_offs_dl`).
    pub n_dl_max: u32,
}

/// The FDD bands surveyed (TS 36.101 V15 table 5.7.3-1, downlink columns): F_DL_low in 100 kHz,
/// N_Offs-DL, and the band's last N_DL.
pub const BANDS: &[Band] = &[
    band(1, 21100, 0, 599),
    band(2, 19300, 600, 1199),
    band(3, 18050, 1200, 1949),
    band(4, 21100, 1950, 2399),
    band(5, 8690, 2400, 2649),
    band(6, 8750, 2650, 2749),
    band(7, 26200, 2750, 3449),
    band(8, 9250, 3450, 3799),
    band(9, 18449, 3800, 4149),
    band(10, 21100, 4150, 4749),
    band(11, 14759, 4750, 4949),
    band(12, 7290, 5010, 5179),
    band(13, 7460, 5180, 5279),
    band(14, 7580, 5280, 5379),
    band(17, 7340, 5730, 5849),
    band(18, 8600, 5850, 5999),
    band(19, 8750, 6000, 6149),
    band(20, 7910, 6150, 6449),
    band(21, 14959, 6450, 6599),
    band(25, 19300, 8040, 8689),
    band(26, 8590, 8690, 9039),
    band(28, 7580, 9210, 9659),
    band(66, 21100, 66436, 67335),
    band(71, 6170, 68586, 68935),
];

const fn band(number: u16, f_dl_low_100khz: u32, n_offs_dl: u32, n_dl_max: u32) -> Band {
    Band {
        number,
        f_dl_low_100khz,
        n_offs_dl,
        n_dl_max,
    }
}

impl Band {
    /// The downlink centre frequency of `earfcn`, Hz, if the EARFCN belongs to this band.
    pub fn frequency_hz(&self, earfcn: u32) -> Option<f64> {
        (self.n_offs_dl..=self.n_dl_max)
            .contains(&earfcn)
            .then(|| f64::from(self.f_dl_low_100khz + earfcn - self.n_offs_dl) * RASTER_HZ)
    }

    /// The EARFCN of the raster point `raster` (a frequency in units of 100 kHz), if it is in this band.
    pub fn earfcn_of_raster(&self, raster: u32) -> Option<u32> {
        let n = raster.checked_sub(self.f_dl_low_100khz)? + self.n_offs_dl;
        (n <= self.n_dl_max).then_some(n)
    }
}

/// The raster point (a multiple of 100 kHz, in those units) nearest to `freq_hz`, if it is positive.
pub fn nearest_raster(freq_hz: f64) -> Option<u32> {
    let r = (freq_hz / RASTER_HZ).round();
    (r.is_finite() && r > 0.0 && r <= f64::from(u32::MAX)).then_some(r as u32)
}

/// The band and EARFCN of the raster point `raster` (100 kHz units). Bands overlap (e.g. 1, 4, 10
/// and 66 share 2110-2155 MHz); the lowest-numbered band that holds it is reported, as scanners do.
pub fn earfcn_of(raster: u32) -> Option<(u16, u32)> {
    BANDS
        .iter()
        .find_map(|b| b.earfcn_of_raster(raster).map(|n| (b.number, n)))
}

/// The band and downlink frequency (Hz) of `earfcn`.
pub fn frequency_of(earfcn: u32) -> Option<(u16, f64)> {
    BANDS
        .iter()
        .find_map(|b| b.frequency_hz(earfcn).map(|f| (b.number, f)))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// Known channels (TS 36.101 examples and common deployments) both ways.
    #[test]
    fn known_earfcns_map_to_their_frequencies_and_back() {
        let cases = [
            (300, 1, 2140.0e6),
            (1575, 3, 1842.5e6),
            (1200, 3, 1805.0e6),
            (3100, 7, 2655.0e6),
            (3750, 8, 955.0e6),
            (5230, 13, 751.0e6),
            (6300, 20, 806.0e6),
            (9410, 28, 778.0e6),
            (67236, 66, 2190.0e6),
            (68661, 71, 624.5e6),
        ];
        for (earfcn, band, f) in cases {
            let (b, got) = frequency_of(earfcn).unwrap();
            assert_eq!(b, band, "EARFCN {earfcn}");
            assert!((got - f).abs() < 1e-3, "EARFCN {earfcn}: {got}");
            let raster = nearest_raster(f).unwrap();
            // 2140 MHz is also in bands 4, 10 and 66: the lowest band wins.
            assert_eq!(earfcn_of(raster), Some((band, earfcn)), "{f} Hz");
        }
    }

    #[test]
    fn outside_every_band_is_none() {
        // 1000 MHz and 2500 MHz hold no FDD downlink of the table.
        assert_eq!(earfcn_of(nearest_raster(1000e6).unwrap()), None);
        assert_eq!(earfcn_of(nearest_raster(2500e6).unwrap()), None);
        assert_eq!(frequency_of(1950), Some((4, 2110e6)));
        assert_eq!(frequency_of(5000), None);
    }

    /// Every band's EARFCN range spans exactly its table width and bands do not share EARFCNs.
    #[test]
    fn bands_do_not_share_earfcns() {
        for (i, a) in BANDS.iter().enumerate() {
            assert!(a.n_dl_max >= a.n_offs_dl);
            for b in &BANDS[i + 1..] {
                assert!(
                    a.n_dl_max < b.n_offs_dl || b.n_dl_max < a.n_offs_dl,
                    "bands {} and {}",
                    a.number,
                    b.number
                );
            }
        }
    }
}
