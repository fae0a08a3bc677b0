//! CityJSON 1.0/1.1/2.0 and CityJSONSeq reader: every Building with its BuildingParts merged in, every
//! geometry type (Solid, MultiSolid, CompositeSolid, MultiSurface, CompositeSurface), the highest LoD present
//! (or the one asked for), holes kept. Semantic labels are ignored: what is ground, wall or roof comes from
//! the geometry.
//!
//! A building whose every face is vertical or horizontal is a prism (LoD1 blocks, to their highest roof): its footprint is the boundary of its ground faces or, without one, the bottom edges of its walls.
//! Any other building becomes a mesh ([`crate::mesh::Mesh`]) whose footprint is the outline of its downward
//! faces. Projected CRSs are used as they are: local = projected - centre of the xy extent of all building
//! vertices, heights unchanged. A geographic CRS (EPSG:4326/4979) is converted to ENU like GeoJSON.

use crate::building::{Building, Material, Shape};
use crate::error::{Error, Result};
use crate::map::{Frame, LoadOptions, Map, SkipCounts};
use crate::mesh::{Mesh, RawPolygon, SurfaceClass};
use crate::polygon::{Footprint, PolygonFault};
use geodesy::{EnuFrame, Geodetic};
use numerics::hull2d::convex_hull_2d;
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

/// Height tolerance that decides which vertices lie on a prism's ground or roof, metres: above the 1 mm
/// quantisation of CityJSON `transform`s, below any storey.
const GROUND_TOL_M: f64 = 0.01;
/// Key resolution for matching outline vertices, metres (the 1 mm quantisation of the Delft map).
const KEY_RES_M: f64 = 1e-3;
/// A face counts as horizontal (prism test) if |n_z| of its unit normal exceeds this, vertical if below
/// `1 - this`: 1e-6 ~ 1 mm over a kilometre, far below any drawn slope.
const AXIS_EPS: f64 = 1e-6;
/// Largest coordinate accepted, metres (after `transform`): beyond any projected CRS's range (UTM northings
/// stay under 1e7), so larger values are corrupt.
const MAX_COORD_M: f64 = 1e8;
/// Most shells one building may have (the mesh stores a u16 shell index).
const MAX_SHELLS: usize = u16::MAX as usize;

type Key = (i64, i64);
/// A prism: footprint rings, base and top heights.
type Prism = (Vec<Vec<[f64; 2]>>, f64, f64);
/// Source coordinates -> local coordinates.
type ToLocal = Box<dyn Fn([f64; 3]) -> [f64; 3]>;

/// A building before frame conversion: id, polygons in source coordinates.
struct RawBuilding {
    id: String,
    polys: Vec<RawPolygon>,
}

/// Collects the surfaces (lists of rings of vertex indices) of a geometry, whatever its nesting, with the
/// shell each belongs to. Solids contribute their exterior shell only (interior shells are cavities).
fn surfaces(
    v: &Value,
    ty: &str,
    next_shell: &mut usize,
    out: &mut Vec<(usize, Vec<Vec<usize>>)>,
) -> Option<()> {
    let surf_list = |v: &Value, shell: usize, out: &mut Vec<(usize, Vec<Vec<usize>>)>| {
        for s in v.as_array()? {
            let rings = s
                .as_array()?
                .iter()
                .map(|r| {
                    r.as_array()?
                        .iter()
                        .map(|i| i.as_u64().map(|i| i as usize))
                        .collect::<Option<Vec<_>>>()
                })
                .collect::<Option<Vec<_>>>()?;
            out.push((shell, rings));
        }
        Some(())
    };
    let a = v.as_array()?;
    match ty {
        "MultiSurface" | "CompositeSurface" => {
            surf_list(v, *next_shell, out)?;
            *next_shell += 1;
        }
        "Solid" => {
            surf_list(a.first()?, *next_shell, out)?;
            *next_shell += 1;
        }
        "MultiSolid" | "CompositeSolid" => {
            for solid in a {
                surf_list(solid.as_array()?.first()?, *next_shell, out)?;
                *next_shell += 1;
            }
        }
        _ => return None,
    }
    Some(())
}

fn lod_of(g: &Value) -> String {
    match g.get("lod") {
        Some(Value::String(s)) => s.clone(),
        Some(Value::Number(n)) => n.to_string(),
        _ => String::new(),
    }
}

fn lod_num(s: &str) -> f64 {
    s.parse().unwrap_or(-1.0)
}

/// Whether geometry LoD `g` is what `--lod want` asks for: equal, or `want` without a dot names the whole
/// level ("2" takes "2.2").
fn lod_matches(g: &str, want: &str) -> bool {
    g == want || (!want.contains('.') && g.split('.').next() == Some(want))
}

/// Chains the edges with an odd count into closed rings, largest first.
fn boundary_rings(
    edges: &BTreeMap<(Key, Key), usize>,
    xy: &BTreeMap<Key, [f64; 2]>,
) -> Vec<Vec<[f64; 2]>> {
    let mut adj: BTreeMap<Key, Vec<Key>> = BTreeMap::new();
    for (&(a, b), &n) in edges {
        if n % 2 == 1 {
            adj.entry(a).or_default().push(b);
            adj.entry(b).or_default().push(a);
        }
    }
    let mut rings = Vec::new();
    let mut starts: Vec<Key> = adj.keys().copied().collect();
    starts.sort_unstable();
    for s in starts {
        while adj.get(&s).is_some_and(|v| !v.is_empty()) {
            let Some(&p0) = xy.get(&s) else { break };
            let mut ring = vec![p0];
            let mut cur = s;
            let mut ok = false;
            // A ring has at most as many edges as the graph.
            for _ in 0..=edges.len() {
                let Some(next) = adj.get_mut(&cur).and_then(|v| v.pop()) else {
                    break;
                };
                if let Some(back) = adj.get_mut(&next) {
                    if let Some(pos) = back.iter().position(|k| *k == cur) {
                        back.swap_remove(pos);
                    }
                }
                cur = next;
                if cur == s {
                    ok = true;
                    break;
                }
                match xy.get(&cur) {
                    Some(p) => ring.push(*p),
                    None => break,
                }
            }
            if ok && ring.len() >= 3 {
                rings.push(ring);
            }
        }
    }
    let area = |r: &Vec<[f64; 2]>| {
        let n = r.len();
        (0..n)
            .map(|i| r[i][0] * r[(i + 1) % n][1] - r[(i + 1) % n][0] * r[i][1])
            .sum::<f64>()
            .abs()
    };
    rings.sort_by(|a, b| area(b).total_cmp(&area(a)));
    rings
}

/// A CityJSON document's vertex transform (scale, translate); identity when it has none. The error
/// names the member that is broken.
pub(crate) fn transform(v: &Value) -> std::result::Result<([f64; 3], [f64; 3]), &'static str> {
    let Some(t) = v.get("transform") else {
        return Ok(([1.0; 3], [0.0; 3]));
    };
    let arr = |k: &str| -> Option<[f64; 3]> {
        let a = t.get(k)?.as_array()?;
        Some([
            a.first()?.as_f64()?,
            a.get(1)?.as_f64()?,
            a.get(2)?.as_f64()?,
        ])
    };
    Ok((
        arr("scale").ok_or("bad transform.scale")?,
        arr("translate").ok_or("bad transform.translate")?,
    ))
}

fn key(p: [f64; 2]) -> Key {
    (
        (p[0] / KEY_RES_M).round() as i64,
        (p[1] / KEY_RES_M).round() as i64,
    )
}

/// The outline of a set of rings' edges projected to xy (edges used an even number of times cancel).
fn outline<'a>(rings: impl Iterator<Item = &'a Vec<[f64; 3]>>) -> Vec<Vec<[f64; 2]>> {
    let mut edges: BTreeMap<(Key, Key), usize> = BTreeMap::new();
    let mut xy: BTreeMap<Key, [f64; 2]> = BTreeMap::new();
    for r in rings {
        let n = r.len();
        for e in 0..n {
            let (a, b) = (r[e], r[(e + 1) % n]);
            let (ka, kb) = (key([a[0], a[1]]), key([b[0], b[1]]));
            if ka == kb {
                continue;
            }
            xy.insert(ka, [a[0], a[1]]);
            xy.insert(kb, [b[0], b[1]]);
            *edges
                .entry(if ka < kb { (ka, kb) } else { (kb, ka) })
                .or_default() += 1;
        }
    }
    boundary_rings(&edges, &xy)
}

/// The prism of a building whose faces are all vertical or horizontal (an LoD1 block): (rings, z0, z1), from
/// its lowest to its highest vertex. A block with a stepped roof is thus taken to its highest roof, as the
/// planner always did (conservative for line of sight), so maps of blocks keep their tables and replays.
fn as_prism(polys: &[RawPolygon]) -> Option<Prism> {
    if polys.iter().any(|p| p.shell != polys[0].shell) {
        return None;
    }
    let zs = polys
        .iter()
        .flat_map(|p| p.rings.iter().flatten())
        .map(|v| v[2]);
    let z0 = zs.clone().fold(f64::INFINITY, f64::min);
    let z1 = zs.fold(f64::NEG_INFINITY, f64::max);
    if z1.partial_cmp(&z0) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    let mut ground: Vec<&Vec<[f64; 3]>> = Vec::new();
    for p in polys {
        let outer = &p.rings[0];
        if outer.len() < 3 {
            return None;
        }
        let n = crate::mesh::newell(outer);
        let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        if l == 0.0 {
            continue;
        }
        let nz = (n[2] / l).abs();
        if nz > 1.0 - AXIS_EPS {
            if outer.iter().all(|v| (v[2] - z0).abs() <= GROUND_TOL_M) {
                ground.extend(p.rings.iter());
            }
        } else if nz > AXIS_EPS {
            return None;
        }
    }
    let rings = if ground.is_empty() {
        // Solids without a ground surface (the Delft LoD1 ones): the bottom edges of the walls.
        let mut edges: BTreeMap<(Key, Key), usize> = BTreeMap::new();
        let mut xy: BTreeMap<Key, [f64; 2]> = BTreeMap::new();
        for p in polys {
            let r = &p.rings[0];
            for e in 0..r.len() {
                let (a, b) = (r[e], r[(e + 1) % r.len()]);
                if (a[2] - z0).abs() > GROUND_TOL_M || (b[2] - z0).abs() > GROUND_TOL_M {
                    continue;
                }
                let (ka, kb) = (key([a[0], a[1]]), key([b[0], b[1]]));
                if ka == kb {
                    continue;
                }
                xy.insert(ka, [a[0], a[1]]);
                xy.insert(kb, [b[0], b[1]]);
                *edges
                    .entry(if ka < kb { (ka, kb) } else { (kb, ka) })
                    .or_default() += 1;
            }
        }
        boundary_rings(&edges, &xy)
    } else {
        outline(ground.into_iter())
    };
    (!rings.is_empty()).then_some((rings, z0, z1))
}

fn fault_count(skipped: &mut SkipCounts, fault: PolygonFault) {
    match fault {
        PolygonFault::TooFewPoints => skipped.too_few_points += 1,
        PolygonFault::SelfIntersecting => skipped.self_intersecting += 1,
        PolygonFault::NonFinite => skipped.bad_geometry += 1,
    }
}

/// Renumbers the vertex indices of every geometry of `objects` by `offset` (CityJSONSeq features carry
/// their own vertex lists).
fn shift_indices(v: &mut Value, offset: u64) {
    match v {
        Value::Array(a) => a.iter_mut().for_each(|x| shift_indices(x, offset)),
        Value::Number(n) => {
            if let Some(i) = n.as_u64() {
                *v = Value::from(i + offset);
            }
        }
        _ => {}
    }
}

/// Merges a CityJSONSeq stream (a CityJSON header, then CityJSONFeature lines) into one CityJSON object.
pub(crate) fn merge_seq(path: &Path, values: Vec<Value>) -> Result<Value> {
    let mut it = values.into_iter();
    let mut head = it
        .next()
        .ok_or_else(|| Error::format(path, "CityJSONSeq: empty"))?;
    let mut verts: Vec<Value> = head
        .get("vertices")
        .and_then(Value::as_array)
        .cloned()
        .unwrap_or_default();
    let mut objects = head
        .get("CityObjects")
        .and_then(Value::as_object)
        .cloned()
        .unwrap_or_default();
    for (n, mut f) in it.enumerate() {
        if f.get("type").and_then(Value::as_str) != Some("CityJSONFeature") {
            return Err(Error::format(
                path,
                format!("CityJSONSeq: line {} is not a CityJSONFeature", n + 2),
            ));
        }
        let offset = verts.len() as u64;
        if let Some(Value::Array(v)) = f.get_mut("vertices").map(std::mem::take) {
            verts.extend(v);
        }
        if let Some(Value::Object(objs)) = f.get_mut("CityObjects").map(std::mem::take) {
            for (k, mut o) in objs {
                if let Some(Value::Array(gs)) = o.get_mut("geometry") {
                    for g in gs {
                        if let Some(b) = g.get_mut("boundaries") {
                            shift_indices(b, offset);
                        }
                    }
                }
                objects.insert(k, o);
            }
        }
    }
    if let Value::Object(h) = &mut head {
        h.insert("vertices".into(), Value::Array(verts));
        h.insert("CityObjects".into(), Value::Object(objects));
    }
    Ok(head)
}

/// The EPSG codes named in a CityJSON `referenceSystem` (an OGC URL, a compound-CRS URL or "EPSG:n").
pub(crate) fn epsg_codes(crs: &str) -> Vec<String> {
    let mut out = Vec::new();
    for (i, _) in crs.match_indices("EPSG") {
        let tail = &crs[i + 4..];
        let tail = tail.trim_start_matches(|c: char| !c.is_ascii_digit());
        // Skip the "0" version field of OGC URLs (EPSG/0/7415).
        let tail = tail.strip_prefix("0/").unwrap_or(tail);
        let code: String = tail.chars().take_while(char::is_ascii_digit).collect();
        if !code.is_empty() && code != "0" {
            out.push(code);
        }
    }
    out
}

pub(crate) fn read(path: &Path, v: &Value, opts: &LoadOptions) -> Result<Map> {
    let fmt = |m: &str| Error::format(path, format!("CityJSON: {m}"));
    let version = v.get("version").and_then(Value::as_str).unwrap_or("");
    if !(version.starts_with("1.0") || version.starts_with("1.1") || version.starts_with("2.")) {
        return Err(fmt(&format!(
            "version {version:?} not supported (need 1.0, 1.1 or 2.0)"
        )));
    }
    let verts = read_vertices(v).map_err(|m| fmt(&m))?;
    let crs = v
        .pointer("/metadata/referenceSystem")
        .and_then(Value::as_str)
        .unwrap_or("")
        .to_owned();
    let objects = v
        .get("CityObjects")
        .and_then(Value::as_object)
        .ok_or_else(|| fmt("no \"CityObjects\" object"))?;
    let mut skipped = SkipCounts::default();
    let raw = raw_buildings(path, objects, &verts, opts, &mut skipped);
    if raw.is_empty() {
        return Err(fmt(&format!(
            "no Building/BuildingPart with usable geometry (skipped {skipped:?})"
        )));
    }
    let (frame, to_local) = local_frame(path, &crs, &raw, opts)?;
    let buildings = raw
        .into_iter()
        .filter_map(|rb| to_building(path, rb, &to_local, &mut skipped))
        .collect();
    Ok(Map {
        buildings,
        frame,
        skipped,
    })
}

/// The shared vertex list with the `transform` applied; the error is the message without the path.
fn read_vertices(v: &Value) -> std::result::Result<Vec<[f64; 3]>, String> {
    let (scale, translate) = transform(v).map_err(str::to_owned)?;
    v.get("vertices")
        .and_then(Value::as_array)
        .ok_or_else(|| "no \"vertices\" array".to_owned())?
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let a = p
                .as_array()
                .filter(|a| a.len() == 3)
                .ok_or_else(|| format!("vertex {i} is not [x, y, z]"))?;
            let mut o = [0.0; 3];
            for k in 0..3 {
                o[k] = a[k]
                    .as_f64()
                    .ok_or_else(|| format!("vertex {i} is not numeric"))?
                    * scale[k]
                    + translate[k];
            }
            Ok(o)
        })
        .collect()
}

/// The id of the Building that `id` belongs to: itself, or the first ancestor of type Building (the
/// last one reached when the chain ends or loops).
fn root_of(objects: &serde_json::Map<String, Value>, id: &str) -> String {
    let mut cur = id.to_owned();
    // Parent chains are short; the bound stops a cycle.
    for _ in 0..16 {
        let o = &objects[&cur];
        if o.get("type").and_then(Value::as_str) == Some("Building") {
            return cur;
        }
        match o
            .get("parents")
            .and_then(Value::as_array)
            .and_then(|p| p.first())
            .and_then(Value::as_str)
            .filter(|p| objects.contains_key(*p))
        {
            Some(p) => cur = p.to_owned(),
            None => return cur,
        }
    }
    cur
}

/// The geometries of one object at the LoD asked for, else at its highest LoD.
fn chosen_lod<'a>(geoms: &'a [Value], opts: &LoadOptions) -> Vec<&'a Value> {
    match &opts.lod {
        Some(want) => geoms
            .iter()
            .filter(|g| lod_matches(&lod_of(g), want))
            .collect(),
        None => {
            let best = geoms
                .iter()
                .map(|g| lod_num(&lod_of(g)))
                .fold(f64::NEG_INFINITY, f64::max);
            geoms
                .iter()
                .filter(|g| lod_num(&lod_of(g)) == best)
                .collect()
        }
    }
}

/// Every Building with its BuildingParts' polygons merged in, in source coordinates, in id order;
/// buildings without usable geometry are counted in `skipped` and left out.
fn raw_buildings(
    path: &Path,
    objects: &serde_json::Map<String, Value>,
    verts: &[[f64; 3]],
    opts: &LoadOptions,
    skipped: &mut SkipCounts,
) -> Vec<RawBuilding> {
    // Each Building collects its own geometry and its parts'; keyed by the root Building's id.
    let mut by_root: BTreeMap<String, RawBuilding> = BTreeMap::new();
    let mut keys: Vec<&String> = objects.keys().collect();
    keys.sort();
    for id in keys {
        let o = &objects[id];
        let ty = o.get("type").and_then(Value::as_str).unwrap_or("");
        if ty != "Building" && ty != "BuildingPart" {
            skipped.not_building += 1;
            continue;
        }
        let geoms = o
            .get("geometry")
            .and_then(Value::as_array)
            .cloned()
            .unwrap_or_default();
        let root = root_of(objects, id);
        if geoms.is_empty() {
            // A Building made only of BuildingParts has no geometry of its own.
            by_root.entry(root.clone()).or_insert_with(|| RawBuilding {
                id: root,
                polys: Vec::new(),
            });
            continue;
        }
        let chosen = chosen_lod(&geoms, opts);
        if chosen.is_empty() {
            skipped.lod_missing += 1;
            continue;
        }
        let entry = by_root.entry(root.clone()).or_insert_with(|| RawBuilding {
            id: root,
            polys: Vec::new(),
        });
        if !add_geometries(&chosen, verts, entry, skipped) {
            tracing::warn!("{}: {id}: malformed boundaries", path.display());
            skipped.bad_geometry += 1;
        }
    }
    by_root
        .into_values()
        .filter(|b| {
            if b.polys.is_empty() {
                tracing::warn!("{}: {}: no usable geometry, skipped", path.display(), b.id);
                skipped.bad_geometry += 1;
                false
            } else {
                true
            }
        })
        .collect()
}

/// Appends the surfaces of `chosen` to `entry`, each solid or surface collection a new shell; false when
/// some boundary was malformed (what could be read is kept).
fn add_geometries(
    chosen: &[&Value],
    verts: &[[f64; 3]],
    entry: &mut RawBuilding,
    skipped: &mut SkipCounts,
) -> bool {
    let mut next_shell = entry
        .polys
        .iter()
        .map(|p| p.shell as usize + 1)
        .max()
        .unwrap_or(0);
    let mut bad = false;
    for g in chosen {
        let gty = g.get("type").and_then(Value::as_str).unwrap_or("");
        if !matches!(
            gty,
            "Solid" | "MultiSolid" | "CompositeSolid" | "MultiSurface" | "CompositeSurface"
        ) {
            // GeometryInstance (templates), points, lines.
            skipped.unsupported_geometry += 1;
            continue;
        }
        let mut surfs = Vec::new();
        let ok = g
            .get("boundaries")
            .and_then(|b| surfaces(b, gty, &mut next_shell, &mut surfs))
            .is_some();
        if !ok {
            bad = true;
            continue;
        }
        for (shell, rings) in surfs {
            if shell >= MAX_SHELLS {
                bad = true;
                break;
            }
            let pts: Option<Vec<Vec<[f64; 3]>>> = rings
                .iter()
                .map(|r| r.iter().map(|&i| verts.get(i).copied()).collect())
                .collect();
            match pts {
                Some(rings)
                    if rings
                        .iter()
                        .flatten()
                        .flatten()
                        .all(|c| c.is_finite() && c.abs() < MAX_COORD_M) =>
                {
                    entry.polys.push(RawPolygon {
                        rings,
                        shell: shell as u16,
                    })
                }
                _ => skipped.bad_surfaces += 1,
            }
        }
    }
    !bad
}

/// The map's local frame and the conversion into it: ENU about `--origin` (default the centre of the
/// buildings' extent) for a geographic CRS, else the projected CRS less that centre.
fn local_frame(
    path: &Path,
    crs: &str,
    raw: &[RawBuilding],
    opts: &LoadOptions,
) -> Result<(Frame, ToLocal)> {
    let codes = epsg_codes(crs);
    let geographic = codes.first().is_some_and(|c| c == "4326" || c == "4979");
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in raw
        .iter()
        .flat_map(|r| r.polys.iter().flat_map(|p| p.rings.iter().flatten()))
    {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let centre = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])];
    if geographic {
        let o = opts.origin.unwrap_or(Geodetic {
            lat_deg: centre[1],
            lon_deg: centre[0],
            alt_m: 0.0,
        });
        let enu = EnuFrame::new(o);
        return Ok((
            Frame::Enu(enu),
            Box::new(move |p| {
                let e = enu.to_enu(Geodetic {
                    lat_deg: p[1],
                    lon_deg: p[0],
                    alt_m: 0.0,
                });
                [e[0], e[1], p[2]]
            }),
        ));
    }
    if opts.origin.is_some() {
        return Err(Error::invalid(
            "--origin",
            format!("{}: map is in projected CRS {crs:?}; its own frame is used (converting it to WGS-84 is not supported)", path.display()),
        ));
    }
    let c = centre;
    Ok((
        Frame::Projected {
            crs: if codes.is_empty() {
                "unknown".into()
            } else {
                format!("EPSG:{}", codes.join("+"))
            },
            offset: [c[0], c[1], 0.0],
        },
        Box::new(move |p| [p[0] - c[0], p[1] - c[1], p[2]]),
    ))
}

/// One building in local coordinates: a prism when every face is vertical or horizontal, else a mesh
/// with its ground outline; None (counted in `skipped`) when nothing usable is left.
fn to_building(
    path: &Path,
    rb: RawBuilding,
    to_local: &ToLocal,
    skipped: &mut SkipCounts,
) -> Option<Building> {
    let polys: Vec<RawPolygon> = rb
        .polys
        .into_iter()
        .map(|p| RawPolygon {
            rings: p
                .rings
                .iter()
                .map(|r| r.iter().map(|v| to_local(*v)).collect())
                .collect(),
            shell: p.shell,
        })
        .filter(|p| !p.rings.is_empty() && !p.rings[0].is_empty())
        .collect();
    if polys.is_empty() {
        skipped.bad_geometry += 1;
        return None;
    }
    if let Some((rings, z0, z1)) = as_prism(&polys) {
        match Footprint::new(rings) {
            Ok(footprint) => {
                return Some(Building::prism(
                    rb.id,
                    footprint,
                    z0,
                    z1,
                    Material::default(),
                ));
            }
            // A prism whose outline does not close is still a valid mesh: fall through.
            Err(fault) => tracing::info!(
                "{}: {}: prism outline {fault:?}, read as a mesh",
                path.display(),
                rb.id
            ),
        }
    }
    let (mesh, rep) = Mesh::new(polys);
    skipped.non_planar_split += rep.non_planar_split;
    skipped.degenerate_faces += rep.degenerate;
    skipped.duplicate_faces += rep.duplicate;
    skipped.untriangulable_faces += rep.untriangulable;
    let Some(mesh) = mesh else {
        tracing::warn!("{}: {}: no face with area, skipped", path.display(), rb.id);
        skipped.bad_geometry += 1;
        return None;
    };
    let Some(footprint) = mesh_footprint(&mesh) else {
        tracing::warn!("{}: {}: no ground outline, skipped", path.display(), rb.id);
        fault_count(skipped, PolygonFault::TooFewPoints);
        return None;
    };
    let (z0, z1) = (mesh.bbox[2], mesh.bbox[5]);
    if z1.partial_cmp(&z0) != Some(std::cmp::Ordering::Greater) {
        skipped.bad_geometry += 1;
        return None;
    }
    Some(Building {
        id: rb.id,
        footprint,
        z_min: z0,
        z_max: z1,
        material: Material::default(),
        shape: Shape::Mesh(Arc::new(mesh)),
    })
}

/// The ground outline of a mesh: its downward faces, else its roofs, else the convex hull.
fn mesh_footprint(mesh: &Mesh) -> Option<Footprint> {
    let pick = |class: SurfaceClass| {
        let rings = mesh
            .faces
            .iter()
            .filter(|f| f.class == class)
            .flat_map(|f| std::iter::once(&f.outer).chain(f.holes.iter()));
        Footprint::new(outline(rings)).ok()
    };
    pick(SurfaceClass::Underside)
        .or_else(|| pick(SurfaceClass::Roof))
        .or_else(|| {
            let pts = mesh
                .faces
                .iter()
                .flat_map(|f| f.outer.iter().map(|p| [p[0], p[1]]))
                .collect();
            Footprint::new(vec![convex_hull_2d(pts)]).ok()
        })
}
