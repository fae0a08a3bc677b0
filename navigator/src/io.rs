//! Readers for the navigator's input files: GNSS fixes (CSV in ENU or lat/lon, NMEA GGA), `track` CSV
//! pseudoranges, towers, the planner's table and truth. Every error names the file and the 1-based line.

use crate::ekf::GnssFix;
use crate::error::{Error, Result};
use crate::navigate::TowerPosition;
use crate::table::{RowTable, TableRow};
use crate::track::TrackRow;
use geodesy::{EnuFrame, Geodetic};
use numerics::SPEED_OF_LIGHT_M_S as C;
use std::collections::HashMap;
use std::path::Path;

/// NMEA GGA carries HDOP, not a covariance: the horizontal 1-sigma per axis is HDOP times this user range
/// error, m (a typical single-frequency code receiver's UERE; Kaplan & Hegarty, Understanding GPS, table 7.4).
pub const NMEA_UERE_M: f64 = 5.0;
/// Vertical to horizontal sigma ratio for GGA fixes (VDOP is typically ~1.5 HDOP for an open sky).
pub const NMEA_VERTICAL_RATIO: f64 = 1.5;

/// Reads a file, or stdin for "-".
pub fn read_text(path: &Path) -> Result<String> {
    if path.as_os_str() == "-" {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut std::io::stdin(), &mut s)
            .map_err(|e| Error::io(path, e))?;
        Ok(s)
    } else {
        std::fs::read_to_string(path).map_err(|e| Error::io(path, e))
    }
}

/// A parsed CSV: header names and rows of trimmed fields with their 1-based line numbers.
struct Csv<'a> {
    path: &'a Path,
    cols: HashMap<String, usize>,
    header: Vec<String>,
    rows: Vec<(usize, Vec<&'a str>)>,
}

fn parse_csv<'a>(path: &'a Path, text: &'a str) -> Result<Csv<'a>> {
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
    let Some((_, head)) = lines.next() else {
        return Err(Error::format(path, 0, "empty file (expected a CSV header)"));
    };
    let header: Vec<String> = head.split(',').map(|s| s.trim().to_string()).collect();
    let cols = header
        .iter()
        .enumerate()
        .map(|(i, h)| (h.clone(), i))
        .collect();
    let mut rows = Vec::new();
    for (n, l) in lines {
        let f: Vec<&str> = l.split(',').map(str::trim).collect();
        if f.len() != header.len() {
            return Err(Error::format(
                path,
                n,
                format!("{} fields, the header has {}", f.len(), header.len()),
            ));
        }
        rows.push((n, f));
    }
    Ok(Csv {
        path,
        cols,
        header,
        rows,
    })
}

impl<'a> Csv<'a> {
    fn has(&self, name: &str) -> bool {
        self.cols.contains_key(name)
    }
    fn col(&self, name: &str) -> Result<usize> {
        self.cols.get(name).copied().ok_or_else(|| {
            Error::format(
                self.path,
                1,
                format!(
                    "missing column `{name}` (header: {})",
                    self.header.join(",")
                ),
            )
        })
    }
    fn num(&self, line: usize, row: &[&str], col: usize) -> Result<f64> {
        let s = row[col];
        match s.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            Ok(v) => Err(Error::format(
                self.path,
                line,
                format!("`{}` is {v}", self.header[col]),
            )),
            Err(_) => Err(Error::format(
                self.path,
                line,
                format!("`{}`: cannot parse `{s}` as a number", self.header[col]),
            )),
        }
    }
    fn int<T: std::str::FromStr>(&self, line: usize, row: &[&str], col: usize) -> Result<T> {
        row[col].parse::<T>().map_err(|_| {
            Error::format(
                self.path,
                line,
                format!(
                    "`{}`: `{}` is not a valid integer here",
                    self.header[col], row[col]
                ),
            )
        })
    }
}

/// Position columns: ENU (x_m, y_m, z_m) or geodetic (lat_deg, lon_deg, alt_m, needing a frame).
fn position(
    csv: &Csv<'_>,
    frame: Option<&EnuFrame>,
    line: usize,
    row: &[&str],
) -> Result<[f64; 3]> {
    if csv.has("x_m") || !csv.has("lat_deg") {
        let (x, y, z) = (csv.col("x_m")?, csv.col("y_m")?, csv.col("z_m")?);
        return Ok([
            csv.num(line, row, x)?,
            csv.num(line, row, y)?,
            csv.num(line, row, z)?,
        ]);
    }
    let (la, lo, al) = (csv.col("lat_deg")?, csv.col("lon_deg")?, csv.col("alt_m")?);
    let Some(frame) = frame else {
        return Err(Error::format(
            csv.path,
            line,
            "lat/lon positions need --origin lat,lon,alt to convert to ENU",
        ));
    };
    let g = Geodetic {
        lat_deg: csv.num(line, row, la)?,
        lon_deg: csv.num(line, row, lo)?,
        alt_m: csv.num(line, row, al)?,
    };
    if g.lat_deg.abs() > 90.0 || g.lon_deg.abs() > 180.0 {
        return Err(Error::format(
            csv.path,
            line,
            "latitude/longitude out of range",
        ));
    }
    Ok(frame.to_enu(g))
}

fn check_time(
    path: &Path,
    line: usize,
    prev: &mut Option<f64>,
    t: f64,
    strict: bool,
) -> Result<()> {
    if let Some(p) = *prev {
        if t < p || (strict && t == p) {
            return Err(Error::format(
                path,
                line,
                format!("time {t} s is not after the previous row's {p} s (times must increase)"),
            ));
        }
    }
    *prev = Some(t);
    Ok(())
}

fn positive_sigma(csv: &Csv<'_>, line: usize, v: f64, what: &str) -> Result<f64> {
    if v > 0.0 {
        Ok(v)
    } else {
        Err(Error::format(
            csv.path,
            line,
            format!("`{what}` must be > 0, got {v}"),
        ))
    }
}

/// GNSS fixes: CSV (`t_s,x_m,y_m,z_m,sigma_h_m,sigma_v_m` or with `lat_deg,lon_deg,alt_m`) or NMEA 0183
/// (recognised by a leading `$`; needs a frame, and `nmea_date` as UNIX seconds of 00:00 UTC of the day
/// only when no RMC in the file gives the date).
pub fn read_gnss(
    path: &Path,
    frame: Option<&EnuFrame>,
    nmea_date: Option<i64>,
) -> Result<Vec<GnssFix>> {
    read_gnss_meta(path, frame, nmea_date).map(|g| g.fixes)
}

/// GNSS fixes with what the file says beyond them.
#[derive(Debug, Clone, Default)]
pub struct GnssFile {
    pub fixes: Vec<GnssFix>,
    /// Satellites used per fix (NMEA GGA/GSA; None for CSV), in the fixes' order.
    pub satellites: Vec<Option<u8>>,
    /// What the NMEA parser counted (None for CSV).
    pub nmea: Option<crate::nmea::NmeaCounts>,
}

/// [`read_gnss`] with the satellites of each fix and the NMEA parser's counts.
pub fn read_gnss_meta(
    path: &Path,
    frame: Option<&EnuFrame>,
    nmea_date: Option<i64>,
) -> Result<GnssFile> {
    let text = read_text(path)?;
    if text.trim_start().starts_with('$') {
        return parse_nmea(path, &text, frame, nmea_date);
    }
    let csv = parse_csv(path, &text)?;
    let (ct, ch, cv) = (
        csv.col("t_s")?,
        csv.col("sigma_h_m")?,
        csv.col("sigma_v_m")?,
    );
    let mut out = Vec::with_capacity(csv.rows.len());
    let mut prev = None;
    for (line, row) in &csv.rows {
        let t = csv.num(*line, row, ct)?;
        check_time(path, *line, &mut prev, t, true)?;
        let sh = positive_sigma(&csv, *line, csv.num(*line, row, ch)?, "sigma_h_m")?;
        let sv = positive_sigma(&csv, *line, csv.num(*line, row, cv)?, "sigma_v_m")?;
        out.push(GnssFix {
            t_s: t,
            pos_m: position(&csv, frame, *line, row)?,
            sigma_h_m: sh,
            sigma_v_m: sv,
        });
    }
    Ok(GnssFile {
        satellites: vec![None; out.len()],
        fixes: out,
        nmea: None,
    })
}

/// Most malformed sentences in an NMEA file before it is refused as not NMEA at all (a stray bad
/// sentence is skipped and counted; a file of them is the wrong file).
const NMEA_MAX_BAD_FRACTION: f64 = 0.5;

fn parse_nmea(
    path: &Path,
    text: &str,
    frame: Option<&EnuFrame>,
    day: Option<i64>,
) -> Result<GnssFile> {
    let frame =
        frame.ok_or_else(|| Error::format(path, 0, "NMEA fixes need --origin lat,lon,alt"))?;
    // The date: the file's first RMC (the GGAs before it belong to its day), else the one given.
    let first = crate::nmea::first_rmc_day(text).or(day);
    if first.is_none() {
        return Err(Error::format(
            path,
            0,
            "NMEA GGA carries no date and no RMC gives one: give --nmea-date YYYY-MM-DD",
        ));
    }
    let mut p = crate::nmea::NmeaParser::new(first);
    let mut out = GnssFile::default();
    let mut prev = None;
    for (i, raw) in text.lines().enumerate() {
        let Some(f) = p.push_line(raw) else { continue };
        if prev.is_some_and(|t| f.t_s <= t) {
            return Err(Error::format(
                path,
                i + 1,
                format!(
                    "time {} s is not after the previous fix's (times must increase)",
                    f.t_s
                ),
            ));
        }
        prev = Some(f.t_s);
        out.fixes.push(GnssFix {
            t_s: f.t_s,
            pos_m: frame.to_enu(f.pos),
            sigma_h_m: f.sigma_h_m,
            sigma_v_m: f.sigma_v_m,
        });
        out.satellites.push(f.satellites);
    }
    let c = p.counts;
    let bad = c.bad_checksum + c.malformed;
    if c.sentences > 0 && bad as f64 > NMEA_MAX_BAD_FRACTION * c.sentences as f64 {
        return Err(Error::format(
            path,
            0,
            format!(
                "{bad} of {} lines are not valid NMEA sentences",
                c.sentences
            ),
        ));
    }
    out.nmea = Some(c);
    Ok(out)
}

/// Columns of the `track` CSV a pseudorange file must have (SPEC section 6): every other column may be
/// absent, or empty on a row.
pub const TRACK_REQUIRED: [&str; 3] = ["t_s", "pci", "pseudorange_m"];
/// The optional columns of the `track` CSV the navigator reads (the rest of a file's columns are ignored).
pub const TRACK_OPTIONAL: [&str; 6] = [
    "sfn",
    "frame_start_sample",
    "doppler_hz",
    "cn0_dbhz",
    "locked",
    "sigma_m",
];

/// The frame number of a row without `sfn`: by SPEC section 3, `rho = c * wrap(t_rx - 0.01 s * SFN)`, so
/// `t_rx - rho / c` is the frame's nominal start `0.01 s * SFN` (modulo 10.24 s) up to the receiver's
/// clock offset (microseconds); rounded to the 10 ms frame, the UAV and the base give one frame the same
/// number, which is all pairing needs.
pub fn sfn_from_time(t_s: f64, pseudorange_m: f64) -> u16 {
    let frames = ((t_s - pseudorange_m / C) / FRAME_S).round();
    frames.rem_euclid(SFN_COUNT) as u16
}

/// 10 ms: one LTE radio frame (3GPP TS 36.211 section 4.1).
const FRAME_S: f64 = 0.01;
/// Frame numbers repeat after 1024 frames (the SFN is 10 bits).
const SFN_COUNT: f64 = 1024.0;

/// Pseudoranges in the `track` CSV form, as this receiver writes them or as others do: only `t_s`, `pci`
/// and `pseudorange_m` are required; `sfn` (else [`sfn_from_time`]), `sigma_m` (else NaN: the filter's
/// own noise), `locked` (else locked) and the rest may be absent or empty. Rows increase in time within
/// each cell, in any order across cells; the result is sorted by time (stable). A row repeating an
/// earlier one's cell and time, a time that goes back within a cell, a non-finite value or a missing
/// required column is an error naming the file, the line and the column. Columns the navigator does not
/// read are ignored, named once in `ignored` for the caller to warn about.
pub fn read_track_with_notes(path: &Path) -> Result<(Vec<TrackRow>, Vec<String>)> {
    let text = read_text(path)?;
    let csv = parse_csv(path, &text)?;
    let [ct, cp, cr] = TRACK_REQUIRED.map(|n| csv.col(n));
    let (ct, cp, cr) = (ct?, cp?, cr?);
    let opt = TRACK_OPTIONAL.map(|n| csv.cols.get(n).copied());
    let [c_sfn, c_fss, c_dop, c_cn0, c_lock, c_sig] = opt;
    let ignored: Vec<String> = csv
        .header
        .iter()
        .filter(|h| !TRACK_REQUIRED.contains(&h.as_str()) && !TRACK_OPTIONAL.contains(&h.as_str()))
        .cloned()
        .collect();
    // An optional number: NaN when the column is absent or the field empty.
    let maybe = |l: usize, row: &[&str], c: Option<usize>| -> Result<f64> {
        match c {
            Some(c) if !row[c].is_empty() => csv.num(l, row, c),
            _ => Ok(f64::NAN),
        }
    };
    let mut out = Vec::with_capacity(csv.rows.len());
    // Per PCI: the last row's time and line.
    let mut last: HashMap<u16, (f64, usize)> = HashMap::new();
    for (line, row) in &csv.rows {
        let l = *line;
        let t = csv.num(l, row, ct)?;
        let pci: u16 = csv.int(l, row, cp)?;
        if pci > 503 {
            return Err(Error::format(
                path,
                l,
                format!("`pci`: {pci} out of range (0..=503)"),
            ));
        }
        let rho = csv.num(l, row, cr)?;
        if let Some(&(tp, lp)) = last.get(&pci) {
            if t == tp {
                return Err(Error::format(
                    path,
                    l,
                    format!("duplicate row: PCI {pci} at `t_s` {t} s is already on line {lp}"),
                ));
            }
            if t < tp {
                return Err(Error::format(
                    path,
                    l,
                    format!(
                        "`t_s`: {t} s is before PCI {pci}'s previous row (line {lp}, {tp} s): times must increase within a cell"
                    ),
                ));
            }
        }
        last.insert(pci, (t, l));
        let sfn = match c_sfn {
            Some(c) if !row[c].is_empty() => {
                let sfn: u16 = csv.int(l, row, c)?;
                if sfn > 1023 {
                    return Err(Error::format(
                        path,
                        l,
                        format!("`sfn`: {sfn} out of range (0..=1023)"),
                    ));
                }
                sfn
            }
            _ => sfn_from_time(t, rho),
        };
        let locked = match c_lock.map(|c| row[c]) {
            None | Some("" | "1" | "true") => true,
            Some("0" | "false") => false,
            Some(s) => {
                return Err(Error::format(
                    path,
                    l,
                    format!("`locked`: `{s}` is not 0/1"),
                ))
            }
        };
        let sigma_m = maybe(l, row, c_sig)?;
        if sigma_m <= 0.0 {
            return Err(Error::format(
                path,
                l,
                format!("`sigma_m`: must be > 0, got {sigma_m}"),
            ));
        }
        out.push(TrackRow {
            t_s: t,
            pci,
            sfn,
            frame_start_sample: maybe(l, row, c_fss)?,
            pseudorange_m: rho,
            doppler_hz: maybe(l, row, c_dop)?,
            cn0_dbhz: maybe(l, row, c_cn0)?,
            locked,
            sigma_m,
        });
    }
    out.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
    Ok((out, ignored))
}

/// [`read_track_with_notes`], the ignored columns named in one warning.
pub fn read_track(path: &Path) -> Result<Vec<TrackRow>> {
    let (rows, ignored) = read_track_with_notes(path)?;
    if !ignored.is_empty() {
        tracing::warn!(
            "{}: column(s) {} not used by the navigator: ignored",
            path.display(),
            ignored.join(", ")
        );
    }
    Ok(rows)
}

/// Towers: `pci,x_m,y_m,z_m` or `pci,lat_deg,lon_deg,alt_m`.
pub fn read_towers(path: &Path, frame: Option<&EnuFrame>) -> Result<Vec<TowerPosition>> {
    let text = read_text(path)?;
    let csv = parse_csv(path, &text)?;
    let cp = csv.col("pci")?;
    let mut out: Vec<TowerPosition> = Vec::with_capacity(csv.rows.len());
    for (line, row) in &csv.rows {
        let pci: u16 = csv.int(*line, row, cp)?;
        if out.iter().any(|t| t.pci == pci) {
            return Err(Error::format(
                path,
                *line,
                format!("pci {pci} listed twice"),
            ));
        }
        out.push(TowerPosition {
            pci,
            pos_m: position(&csv, frame, *line, row)?,
        });
    }
    if out.is_empty() {
        return Err(Error::format(path, 0, "no towers"));
    }
    Ok(out)
}

/// The planner's table: `i,x_m,y_m,z_m,nlos_<pci>...,multipath_<pci>...` with 0/1 flags.
pub fn read_table(path: &Path) -> Result<RowTable> {
    let text = read_text(path)?;
    let csv = parse_csv(path, &text)?;
    let (cx, cy, cz) = (csv.col("x_m")?, csv.col("y_m")?, csv.col("z_m")?);
    let mut flag_cols: Vec<(usize, u16)> = Vec::new();
    for (i, h) in csv.header.iter().enumerate() {
        let pci = h
            .strip_prefix("nlos_")
            .or_else(|| h.strip_prefix("multipath_"));
        if let Some(p) = pci {
            let pci: u16 = p
                .parse()
                .map_err(|_| Error::format(path, 1, format!("column `{h}`: `{p}` is not a PCI")))?;
            flag_cols.push((i, pci));
        }
    }
    let mut pcis: Vec<u16> = flag_cols.iter().map(|c| c.1).collect();
    pcis.sort_unstable();
    pcis.dedup();
    let mut rows = Vec::with_capacity(csv.rows.len());
    for (line, row) in &csv.rows {
        let mut flagged = Vec::new();
        for &(c, pci) in &flag_cols {
            match row[c] {
                "0" => {}
                "1" => {
                    if !flagged.contains(&pci) {
                        flagged.push(pci);
                    }
                }
                s => {
                    return Err(Error::format(
                        path,
                        *line,
                        format!("`{}`: `{s}` is not 0/1", csv.header[c]),
                    ))
                }
            }
        }
        rows.push(TableRow {
            pos_m: [
                csv.num(*line, row, cx)?,
                csv.num(*line, row, cy)?,
                csv.num(*line, row, cz)?,
            ],
            flagged,
        });
    }
    Ok(RowTable::new(rows, pcis))
}

/// Truth: `t_s,x_m,y_m,z_m`, strictly increasing time.
pub fn read_truth(path: &Path, frame: Option<&EnuFrame>) -> Result<Vec<(f64, [f64; 3])>> {
    let text = read_text(path)?;
    let csv = parse_csv(path, &text)?;
    let ct = csv.col("t_s")?;
    let mut out = Vec::with_capacity(csv.rows.len());
    let mut prev = None;
    for (line, row) in &csv.rows {
        let t = csv.num(*line, row, ct)?;
        check_time(path, *line, &mut prev, t, true)?;
        out.push((t, position(&csv, frame, *line, row)?));
    }
    if out.len() < 2 {
        return Err(Error::format(path, 0, "truth needs at least 2 rows"));
    }
    Ok(out)
}

/// Linear interpolation of a truth track at `t`; None outside its time span.
pub fn interpolate(truth: &[(f64, [f64; 3])], t: f64) -> Option<[f64; 3]> {
    let i = truth.partition_point(|(tt, _)| *tt <= t);
    if i == 0 || (i == truth.len() && truth[i - 1].0 < t) {
        return None;
    }
    if i == truth.len() {
        return Some(truth[i - 1].1);
    }
    let (t0, a) = truth[i - 1];
    let (t1, b) = truth[i];
    let f = (t - t0) / (t1 - t0);
    Some([
        a[0] + f * (b[0] - a[0]),
        a[1] + f * (b[1] - a[1]),
        a[2] + f * (b[2] - a[2]),
    ])
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // Tests may unwrap (project rules).
mod tests {
    use super::*;
    use std::io::Write;

    fn file(text: &str) -> tempfile::NamedTempFile {
        let mut f = tempfile::NamedTempFile::new().unwrap();
        f.write_all(text.as_bytes()).unwrap();
        f
    }

    #[test]
    fn gnss_errors_name_the_line() {
        let f = file("t_s,x_m,y_m,z_m,sigma_h_m,sigma_v_m\n1,0,0,0,3,5\n2,0,abc,0,3,5\n");
        let e = read_gnss(f.path(), None, None).unwrap_err().to_string();
        assert!(e.contains(":3:") && e.contains("abc"), "{e}");
        let f = file("t_s,x_m,y_m,z_m,sigma_h_m,sigma_v_m\n2,0,0,0,3,5\n1,0,0,0,3,5\n");
        let e = read_gnss(f.path(), None, None).unwrap_err().to_string();
        assert!(e.contains(":3:") && e.contains("increase"), "{e}");
        let f = file("t_s,x_m,y_m,sigma_h_m,sigma_v_m\n2,0,0,3,5\n");
        let e = read_gnss(f.path(), None, None).unwrap_err().to_string();
        assert!(e.contains("missing column `z_m`"), "{e}");
        let f = file("t_s,x_m,y_m,z_m,sigma_h_m,sigma_v_m\n1,NaN,0,0,3,5\n");
        let e = read_gnss(f.path(), None, None).unwrap_err().to_string();
        assert!(e.contains(":2:") && e.contains("NaN"), "{e}");
    }

    #[test]
    fn gga_parses_with_date_and_origin() {
        let o = Geodetic {
            lat_deg: 48.0 + 7.038 / 60.0,
            lon_deg: 11.0 + 31.0 / 60.0,
            alt_m: 545.4 + 46.9,
        };
        let frame = EnuFrame::new(o);
        let f = file("$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47\n");
        let day = 1_765_000_000 - 1_765_000_000 % 86_400;
        let g = read_gnss(f.path(), Some(&frame), Some(day)).unwrap();
        assert_eq!(g.len(), 1);
        assert!((g[0].t_s - (day as f64 + 12.0 * 3600.0 + 35.0 * 60.0 + 19.0)).abs() < 1e-9);
        assert!(
            g[0].pos_m.iter().all(|v| v.abs() < 1e-3),
            "{:?}",
            g[0].pos_m
        );
        assert!((g[0].sigma_h_m - 0.9 * NMEA_UERE_M).abs() < 1e-12);
        let f = file("$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*48\n");
        assert!(
            read_gnss(f.path(), Some(&frame), Some(day)).is_err(),
            "checksum"
        );
    }

    #[test]
    fn table_flags_and_truth_interpolation() {
        let f = file("i,x_m,y_m,z_m,nlos_1,nlos_2,multipath_1,multipath_2\n0,0,0,0,0,1,1,0\n1,5,0,0,0,0,0,0\n");
        let t = read_table(f.path()).unwrap();
        assert_eq!(t.rows()[0].flagged, vec![2, 1]);
        assert!(t.rows()[1].flagged.is_empty());
        let tr = [(0.0, [0.0, 0.0, 0.0]), (2.0, [2.0, 4.0, 0.0])];
        assert_eq!(interpolate(&tr, 1.0), Some([1.0, 2.0, 0.0]));
        assert_eq!(interpolate(&tr, 3.0), None);
    }
}
