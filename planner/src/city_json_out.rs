//! Buildings written out as CityJSON 2.0 (one LoD2 Solid each, millimetre integer vertices), so that a
//! generated city can be read back by the map reader and planned with `cellnav plan`.

use crate::building::{Building, Shape, V3};
use serde_json::{json, Value};
use std::collections::HashMap;

/// Vertex quantum, metres: CityJSON's usual millimetre `transform.scale`.
const SCALE_M: f64 = 0.001;

/// The buildings as a CityJSON 2.0 document with no reference system (the reader then takes the
/// coordinates as projected metres), and the local-frame offset the reader will apply: the centre of the
/// written vertices' xy extent (towers written next to the map must be shifted by it).
pub fn to_cityjson(buildings: &[Building]) -> (Value, [f64; 2]) {
    let mut verts: Vec<[i64; 3]> = Vec::new();
    let mut seen: HashMap<[i64; 3], usize> = HashMap::new();
    let mut id = |p: V3| -> usize {
        let q = p.map(|c| (c / SCALE_M).round() as i64);
        *seen.entry(q).or_insert_with(|| {
            verts.push(q);
            verts.len() - 1
        })
    };
    let mut objects = serde_json::Map::new();
    for b in buildings {
        let mut faces: Vec<Vec<Vec<usize>>> = Vec::new();
        match &b.shape {
            Shape::Mesh(m) => {
                for f in &m.faces {
                    let mut rings = vec![f.outer.iter().map(|&p| id(p)).collect::<Vec<_>>()];
                    rings.extend(f.holes.iter().map(|h| h.iter().map(|&p| id(p)).collect()));
                    faces.push(rings);
                }
            }
            Shape::Prism => {
                let at = |z: f64| {
                    move |r: &Vec<[f64; 2]>| -> Vec<V3> {
                        r.iter().map(|p| [p[0], p[1], z]).collect()
                    }
                };
                let rings = &b.footprint.rings;
                faces.push(
                    rings
                        .iter()
                        .map(at(b.z_min))
                        .map(|r| r.into_iter().rev().map(&mut id).collect())
                        .collect(),
                );
                faces.push(
                    rings
                        .iter()
                        .map(at(b.z_max))
                        .map(|r| r.into_iter().map(&mut id).collect())
                        .collect(),
                );
                for r in rings {
                    for e in 0..r.len() {
                        let (p, q) = (r[e], r[(e + 1) % r.len()]);
                        faces.push(vec![vec![
                            id([p[0], p[1], b.z_min]),
                            id([q[0], q[1], b.z_min]),
                            id([q[0], q[1], b.z_max]),
                            id([p[0], p[1], b.z_max]),
                        ]]);
                    }
                }
            }
        }
        objects.insert(
            b.id.clone(),
            json!({"type": "Building",
                "geometry": [{"type": "Solid", "lod": "2", "boundaries": [faces]}]}),
        );
    }
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for v in &verts {
        for k in 0..2 {
            let c = v[k] as f64 * SCALE_M;
            lo[k] = lo[k].min(c);
            hi[k] = hi[k].max(c);
        }
    }
    let centre = if verts.is_empty() {
        [0.0; 2]
    } else {
        [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])]
    };
    let doc = json!({
        "type": "CityJSON",
        "version": "2.0",
        "transform": {"scale": [SCALE_M, SCALE_M, SCALE_M], "translate": [0.0, 0.0, 0.0]},
        "metadata": {"title": "cellnav generated city"},
        "CityObjects": objects,
        "vertices": verts,
    });
    (doc, centre)
}
