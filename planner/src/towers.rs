//! Tower list reader: CSV with a header, `pci,x_m,y_m,z_m` in the map's local frame or
//! `pci,lat_deg,lon_deg,alt_m` in WGS-84 (converted through the map's ENU frame).

use crate::error::{Error, Result};
use crate::map::Frame;
use crate::table::Transmitter;
use geodesy::Geodetic;
use std::path::Path;

/// Reads towers from CSV text (`path` names it in errors).
pub fn parse(path: &Path, text: &str, frame: &Frame) -> Result<Vec<Transmitter>> {
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
    let (_, header) = lines
        .next()
        .ok_or_else(|| Error::format(path, "empty towers file"))?;
    let cols: Vec<String> = header
        .split(',')
        .map(|c| c.trim().to_ascii_lowercase())
        .collect();
    let find = |n: &str| cols.iter().position(|c| c == n);
    let pci = find("pci").ok_or_else(|| Error::format(path, "header has no pci column"))?;
    let (geo, idx) = match (
        find("x_m"),
        find("y_m"),
        find("z_m"),
        find("lat_deg"),
        find("lon_deg"),
        find("alt_m"),
    ) {
        (Some(x), Some(y), Some(z), _, _, _) => (false, [x, y, z]),
        (_, _, _, Some(la), Some(lo), Some(al)) => (true, [la, lo, al]),
        _ => {
            return Err(Error::format(
                path,
                "header needs x_m,y_m,z_m or lat_deg,lon_deg,alt_m",
            ))
        }
    };
    let mut out: Vec<Transmitter> = Vec::new();
    for (ln, line) in lines {
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        let get = |i: usize, name: &str| -> Result<f64> {
            let s = f
                .get(i)
                .ok_or_else(|| Error::format(path, format!("line {}: missing {name}", ln + 1)))?;
            s.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    Error::format(
                        path,
                        format!("line {}: {name} {s:?} is not a finite number", ln + 1),
                    )
                })
        };
        let p = f
            .get(pci)
            .and_then(|s| s.parse::<u16>().ok())
            .filter(|p| *p <= 503)
            .ok_or_else(|| {
                Error::format(
                    path,
                    format!("line {}: pci must be an integer 0..503", ln + 1),
                )
            })?;
        let v = [
            get(idx[0], &cols[idx[0]])?,
            get(idx[1], &cols[idx[1]])?,
            get(idx[2], &cols[idx[2]])?,
        ];
        let pos = if geo {
            frame.from_geodetic(Geodetic {
                lat_deg: v[0],
                lon_deg: v[1],
                alt_m: v[2],
            })?
        } else {
            v
        };
        if out.iter().any(|t| t.pci == p) {
            return Err(Error::format(
                path,
                format!("line {}: pci {p} given twice", ln + 1),
            ));
        }
        out.push(Transmitter { pci: p, pos });
    }
    if out.is_empty() {
        return Err(Error::format(path, "no tower rows"));
    }
    Ok(out)
}

/// Reads a towers file.
pub fn read(path: &Path, frame: &Frame) -> Result<Vec<Transmitter>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    parse(path, &text, frame)
}
