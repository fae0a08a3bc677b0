//! GeoJSON (RFC 7946, lon/lat WGS-84) building reader: Polygon/MultiPolygon features extruded to `height`
//! (a number or numeric string) or `building:levels` x 3 m, converted to ENU about the centroid or `--origin`.

use crate::building::{Building, Material, Shape};
use crate::error::{Error, Result};
use crate::map::{Frame, Map, SkipCounts, DEFAULT_HEIGHT_M, LEVEL_HEIGHT_M};
use crate::polygon::{Footprint, PolygonFault};
use geodesy::{EnuFrame, Geodetic};
use serde_json::Value;
use std::path::Path;

/// A numeric property: a JSON number or a string such as "11.3" or "11.3 m". `Err(())` = present but bad.
fn numeric(v: Option<&Value>) -> std::result::Result<Option<f64>, ()> {
    match v {
        None | Some(Value::Null) => Ok(None),
        Some(Value::Number(n)) => n.as_f64().map(Some).ok_or(()),
        Some(Value::String(s)) => {
            let t = s.trim().trim_end_matches('m').trim();
            t.parse::<f64>().map(Some).map_err(|_| ())
        }
        Some(_) => Err(()),
    }
}

type Rings = Vec<Vec<[f64; 2]>>;

fn parse_rings(v: &Value) -> Option<Rings> {
    v.as_array()?
        .iter()
        .map(|ring| {
            ring.as_array()?
                .iter()
                .map(|pt| {
                    let a = pt.as_array()?;
                    Some([a.first()?.as_f64()?, a.get(1)?.as_f64()?])
                })
                .collect::<Option<Vec<_>>>()
        })
        .collect()
}

/// One footprint polygon of a feature, in lon/lat, with its extrusion.
struct RawFeature {
    rings: Rings,
    z_min: f64,
    z_max: f64,
    material: Material,
    id: String,
}

pub(crate) fn read(path: &Path, v: &Value, origin: Option<Geodetic>) -> Result<Map> {
    let features: Vec<&Value> = match v.get("type").and_then(Value::as_str) {
        Some("Feature") => vec![v],
        _ => v
            .get("features")
            .and_then(Value::as_array)
            .ok_or_else(|| Error::format(path, "FeatureCollection without a \"features\" array"))?
            .iter()
            .collect(),
    };
    let mut skipped = SkipCounts::default();
    let mut raw: Vec<RawFeature> = Vec::new();
    for (fi, f) in features.iter().enumerate() {
        let props = f.get("properties").cloned().unwrap_or(Value::Null);
        let id = f
            .get("id")
            .and_then(|x| {
                x.as_str()
                    .map(str::to_owned)
                    .or_else(|| x.as_i64().map(|i| i.to_string()))
            })
            .unwrap_or_else(|| format!("feature{fi}"));
        let geom = f.get("geometry").unwrap_or(&Value::Null);
        let Some(polys) = feature_polygons(path, &id, geom, &mut skipped) else {
            continue;
        };
        if props.get("building").and_then(Value::as_str) == Some("no") {
            skipped.not_building += 1;
            continue;
        }
        let Some((z_min, z_max)) = extrusion(path, &id, &props, &mut skipped) else {
            continue;
        };
        let material = ["building:material", "material"]
            .iter()
            .find_map(|k| {
                props
                    .get(*k)
                    .and_then(Value::as_str)
                    .and_then(Material::parse)
            })
            .unwrap_or_default();
        for rings in polys {
            raw.push(RawFeature {
                rings,
                z_min,
                z_max,
                material,
                id: id.clone(),
            });
        }
    }
    let origin = match origin {
        Some(o) => o,
        None => centroid(&raw)
            .ok_or_else(|| Error::format(path, "no polygon building with coordinates"))?,
    };
    let enu = EnuFrame::new(origin);
    let buildings = raw
        .into_iter()
        .filter_map(|f| to_building(path, &enu, f, &mut skipped))
        .collect();
    Ok(Map {
        buildings,
        frame: Frame::Enu(enu),
        skipped,
    })
}

/// The footprint polygons of a Polygon or MultiPolygon geometry; None (counted) for other geometry types
/// and malformed coordinates.
fn feature_polygons(
    path: &Path,
    id: &str,
    geom: &Value,
    skipped: &mut SkipCounts,
) -> Option<Vec<Rings>> {
    let (kind, polys) = match geom.get("type").and_then(Value::as_str) {
        Some("Polygon") => (
            "Polygon",
            geom.get("coordinates")
                .and_then(parse_rings)
                .map(|r| vec![r]),
        ),
        Some("MultiPolygon") => (
            "MultiPolygon",
            geom.get("coordinates")
                .and_then(Value::as_array)
                .and_then(|ps| ps.iter().map(parse_rings).collect::<Option<Vec<_>>>()),
        ),
        _ => {
            skipped.not_building += 1;
            return None;
        }
    };
    if polys.is_none() {
        tracing::warn!(
            "{}: {id}: malformed {kind} coordinates, skipped",
            path.display()
        );
        skipped.bad_geometry += 1;
    }
    polys
}

/// (z_min, z_max) from `height`, else `building:levels` x 3 m, else the default, above `min_height`;
/// None (counted) when a height is not numeric or the top is not above the base.
fn extrusion(path: &Path, id: &str, props: &Value, skipped: &mut SkipCounts) -> Option<(f64, f64)> {
    let height = numeric(props.get("height"));
    let levels = numeric(props.get("building:levels"));
    let min_h = numeric(props.get("min_height"));
    let (Ok(h), Ok(l), Ok(m)) = (height, levels, min_h) else {
        tracing::warn!("{}: {id}: non-numeric height, skipped", path.display());
        skipped.bad_height += 1;
        return None;
    };
    let z_max = match (h, l) {
        (Some(h), _) => h,
        (None, Some(l)) => l * LEVEL_HEIGHT_M,
        (None, None) => {
            skipped.height_defaulted += 1;
            tracing::info!(
                "{}: {id}: no height, using {DEFAULT_HEIGHT_M} m",
                path.display()
            );
            DEFAULT_HEIGHT_M
        }
    };
    let z_min = m.unwrap_or(0.0);
    if !(z_max.is_finite() && z_min.is_finite() && z_max > z_min) {
        tracing::warn!(
            "{}: {id}: height {z_max} not above base {z_min}, skipped",
            path.display()
        );
        skipped.bad_height += 1;
        return None;
    }
    Some((z_min, z_max))
}

/// The mean of the outer rings' finite vertices, the default ENU origin; None without any.
fn centroid(raw: &[RawFeature]) -> Option<Geodetic> {
    let (mut slat, mut slon, mut n) = (0.0, 0.0, 0usize);
    for p in raw.iter().flat_map(|r| r.rings.first()).flatten() {
        if p[0].is_finite() && p[1].is_finite() {
            slon += p[0];
            slat += p[1];
            n += 1;
        }
    }
    (n > 0).then(|| Geodetic {
        lat_deg: slat / n as f64,
        lon_deg: slon / n as f64,
        alt_m: 0.0,
    })
}

/// The prism of one footprint in ENU; None (counted) for coordinates that are not degrees or a
/// footprint that is not a simple polygon.
fn to_building(
    path: &Path,
    enu: &EnuFrame,
    f: RawFeature,
    skipped: &mut SkipCounts,
) -> Option<Building> {
    let RawFeature {
        rings,
        z_min,
        z_max,
        material,
        id,
    } = f;
    if rings
        .iter()
        .flatten()
        .any(|p| !(p[0].abs() <= 180.0 && p[1].abs() <= 90.0))
    {
        tracing::warn!(
            "{}: {id}: coordinates are not lon/lat degrees, skipped",
            path.display()
        );
        skipped.bad_geometry += 1;
        return None;
    }
    let local: Rings = rings
        .iter()
        .map(|r| {
            r.iter()
                .map(|p| {
                    let e = enu.to_enu(Geodetic {
                        lat_deg: p[1],
                        lon_deg: p[0],
                        alt_m: 0.0,
                    });
                    [e[0], e[1]]
                })
                .collect()
        })
        .collect();
    match Footprint::new(local) {
        Ok(footprint) => Some(Building {
            id,
            footprint,
            z_min,
            z_max,
            material,
            shape: Shape::Prism,
        }),
        Err(fault) => {
            tracing::warn!("{}: {id}: footprint {fault:?}, skipped", path.display());
            match fault {
                PolygonFault::TooFewPoints => skipped.too_few_points += 1,
                PolygonFault::SelfIntersecting => skipped.self_intersecting += 1,
                PolygonFault::NonFinite => skipped.bad_geometry += 1,
            }
            None
        }
    }
}
