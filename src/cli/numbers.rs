//! Parsing of the flags that take comma-separated numbers (`--start x,y,z`, `--origin lat,lon,alt`,
//! `--bounds ...`), one rule and one message for every command.

use anyhow::Context;
use geodesy::Geodetic;

/// Exactly `N` comma-separated finite numbers.
pub fn floats<const N: usize>(s: &str, flag: &str) -> anyhow::Result<[f64; N]> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>().ok().filter(|v| v.is_finite()))
        .collect::<Option<_>>()
        .with_context(|| format!("{flag} {s:?}: not {N} comma-separated finite numbers"))?;
    v.try_into()
        .map_err(|_| anyhow::anyhow!("{flag} {s:?}: need exactly {N} comma-separated numbers"))
}

/// `--origin lat,lon,alt` (degrees, degrees, metres above the ellipsoid), None when not given.
pub fn origin(s: Option<&str>) -> anyhow::Result<Option<Geodetic>> {
    let Some(s) = s else {
        return Ok(None);
    };
    let [lat, lon, alt] = floats::<3>(s, "--origin")?;
    if lat.abs() > 90.0 || lon.abs() > 180.0 {
        anyhow::bail!(
            "--origin {s:?}: latitude must be within +-90 and longitude within +-180 degrees"
        );
    }
    Ok(Some(Geodetic {
        lat_deg: lat,
        lon_deg: lon,
        alt_m: alt,
    }))
}
