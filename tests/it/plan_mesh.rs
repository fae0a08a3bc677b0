//! Buildings as meshes: the LoD2 Munich tile loads whole, every CityJSON geometry type and CityJSONSeq
//! are read, the mesh queries agree with independent ray casts, and prisms give the same table as meshes.

#![allow(clippy::unwrap_used)]

use crate::common;

use planner::building::{Building, Shape};
use planner::config::PlannerConfig;
use planner::grid::Grid;
use planner::index::BuildingIndex;
use planner::map::{LoadOptions, Map};
use planner::mesh::SurfaceClass;
use planner::table::{self, Transmitter};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

fn munich() -> Option<Map> {
    let s = common::shared()?;
    Some(Map::load(&s.join("maps/munich_lod2.city.json"), None).unwrap())
}

#[test]
fn munich_lod2_loads_all_111_buildings_as_meshes_above_sea_level() {
    let Some(m) = munich() else { return };
    assert_eq!(m.buildings.len(), 111, "skipped {:?}", m.skipped);
    // Flat-roofed blocks stay prisms; every sloped or gabled roof makes a mesh.
    let meshes = m
        .buildings
        .iter()
        .filter(|b| matches!(b.shape, Shape::Mesh(_)))
        .count();
    eprintln!("munich: {meshes} of 111 buildings are meshes");
    assert!(meshes > 50, "{meshes}");
    let e = m.extent();
    // The local frame: projected x/y minus the centre of the extent of all building vertices.
    assert!(
        (e[0] + e[3]).abs() < 1e-6 && (e[1] + e[4]).abs() < 1e-6,
        "{e:?}"
    );
    assert!(e[3] - e[0] > 150.0 && e[3] - e[0] < 260.0, "{e:?}");
    // Heights unchanged: above sea level.
    let g = m.ground_m();
    assert!(
        (300.0..320.0).contains(&g) && e[5] > g + 5.0 && e[5] < 360.0,
        "{e:?}"
    );
    let v = m.vertical_reference();
    assert!(v.contains("EPSG:31468") && v.contains("not given"), "{v}");
    // Sloped roofs are faces of their own, with upward normals that are not vertical.
    let sloped = m
        .buildings
        .iter()
        .enumerate()
        .flat_map(|(i, b)| b.faces(i))
        .filter(|f| {
            matches!(
                f.kind,
                planner::building::FaceKind::Surface {
                    class: SurfaceClass::Roof,
                    ..
                }
            ) && f.normal[2] < 0.99
        })
        .count();
    assert!(sloped > 100, "{sloped}");
}

fn towers() -> Vec<Transmitter> {
    vec![
        Transmitter {
            pci: 1,
            pos: [180.0, 60.0, 360.0],
        },
        Transmitter {
            pci: 2,
            pos: [-150.0, -170.0, 345.0],
        },
    ]
}

/// True if all six axis rays from `p` meet a building: a point for which one ray escapes is outside.
fn enclosed(bs: &[Building], p: [f64; 3]) -> bool {
    let (mut iv, mut sc) = (Vec::new(), Vec::new());
    [
        [1.0, 0.0, 0.0],
        [-1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, -1.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.0, 0.0, -1.0],
    ]
    .iter()
    .all(|d| {
        let q = [
            p[0] + 500.0 * d[0],
            p[1] + 500.0 * d[1],
            p[2] + 500.0 * d[2],
        ];
        bs.iter()
            .any(|b| planner::exact::segment_hits(b, p, q, &mut iv, &mut sc))
    })
}

#[test]
fn munich_table_agrees_with_independent_ray_casts() {
    let Some(m) = munich() else { return };
    let g = m.ground_m();
    let e = m.extent();
    let grid = Grid::new([e[0], e[1], g, e[3], e[4], g + 30.0], 2.0).unwrap();
    let index = BuildingIndex::new(&m.buildings);
    let tw = towers();
    let t = table::build(&m.buildings, &index, grid, &tw, &PlannerConfig::default()).unwrap();
    let (mut iv, mut sc) = (Vec::new(), Vec::new());
    let (mut checked, mut agree, mut enclosed_free, mut inside, mut given_away, mut free) =
        (0usize, 0usize, 0usize, 0usize, 0usize, 0usize);
    for idx in (0..t.grid.len()).step_by(7) {
        let p = t.grid.point(idx);
        if !t.is_free(idx) {
            inside += 1;
            if !enclosed(&m.buildings, p) {
                given_away += 1;
            }
            continue;
        }
        free += 1;
        if enclosed(&m.buildings, p) {
            enclosed_free += 1;
        }
        for (k, tower) in tw.iter().enumerate() {
            let hit = m
                .buildings
                .iter()
                .any(|b| planner::exact::segment_hits(b, p, tower.pos, &mut iv, &mut sc));
            checked += 1;
            agree += usize::from(hit == ((t.nlos(idx) >> k) & 1 == 1));
        }
    }
    let rate = agree as f64 / checked as f64;
    eprintln!(
        "munich: NLOS agreement {agree}/{checked} = {:.4}; free points enclosed {enclosed_free}/{free}; \
         inside points with an escaping ray {given_away}/{inside}",
        rate
    );
    assert!(rate >= 0.98, "{rate}");
    assert!(inside > 300 && free > 10_000);
    assert!(
        enclosed_free as f64 <= 0.001 * free as f64,
        "{enclosed_free}"
    );
    assert!(given_away as f64 <= 0.02 * free as f64, "{given_away}");
    // Some points are shadowed, some multipath, some feasible: the labels are not degenerate.
    assert!(t.flags.iter().any(|f| *f as u32 != 0));
    assert!(t.flags.iter().any(|f| (*f >> 32) as u32 != 0));
    assert!(t.feasible_points() > 0 && t.feasible_points() < t.free_points());
}

#[test]
fn delft_prisms_and_their_meshes_give_the_same_table() {
    let Some(s) = common::shared() else { return };
    let m = Map::load(&s.join("maps/delft.city.json"), None).unwrap();
    assert!(m.buildings.iter().all(|b| b.shape == Shape::Prism));
    let meshes: Vec<Building> = m.buildings.iter().map(Building::to_mesh).collect();
    assert!(meshes.iter().all(|b| matches!(b.shape, Shape::Mesh(_))));
    let g = m.ground_m();
    let grid = Grid::new([-70.0, -50.0, g, 70.0, 50.0, g + 24.0], 2.0).unwrap();
    let tw = vec![
        Transmitter {
            pci: 1,
            pos: [150.0, 120.0, 35.0],
        },
        Transmitter {
            pci: 2,
            pos: [-160.0, -40.0, 30.0],
        },
    ];
    let cfg = PlannerConfig::default();
    let a = table::build(
        &m.buildings,
        &BuildingIndex::new(&m.buildings),
        grid,
        &tw,
        &cfg,
    )
    .unwrap();
    let b = table::build(&meshes, &BuildingIndex::new(&meshes), grid, &tw, &cfg).unwrap();
    let n = a.grid.len();
    let diff = |f: &dyn Fn(usize) -> bool| (0..n).filter(|&i| f(i)).count();
    let d_inside = diff(&|i| a.is_free(i) != b.is_free(i));
    let d_nlos = diff(&|i| a.nlos(i) != b.nlos(i));
    let d_mp = diff(&|i| a.multipath(i) != b.multipath(i));
    let d_feas = diff(&|i| a.is_feasible(i) != b.is_feasible(i));
    eprintln!(
        "delft prism vs mesh over {n} points: inside {d_inside}, nlos {d_nlos}, multipath {d_mp}, feasible {d_feas}; \
         volumes {} vs {}",
        a.stats.volumes, b.stats.volumes
    );
    assert!(d_inside as f64 <= 1e-3 * n as f64);
    assert!(d_nlos as f64 <= 1e-3 * n as f64);
    assert!(d_mp as f64 <= 1e-2 * n as f64);
}

/// A small CityJSON city built in the test: vertices and surfaces in source coordinates.
#[derive(Default)]
struct City {
    verts: Vec<[f64; 3]>,
}

impl City {
    fn ring(&mut self, pts: &[[f64; 3]]) -> Vec<usize> {
        pts.iter()
            .map(|p| {
                self.verts.push(*p);
                self.verts.len() - 1
            })
            .collect()
    }
    /// Surfaces of an axis box (ground, 4 walls, roof), each a list of rings.
    fn box_surfaces(&mut self, lo: [f64; 3], hi: [f64; 3]) -> Vec<Vec<Vec<usize>>> {
        let c = |x: f64, y: f64, z: f64| [x, y, z];
        let (x0, y0, z0, x1, y1, z1) = (lo[0], lo[1], lo[2], hi[0], hi[1], hi[2]);
        vec![
            vec![self.ring(&[c(x0, y0, z0), c(x0, y1, z0), c(x1, y1, z0), c(x1, y0, z0)])],
            vec![self.ring(&[c(x0, y0, z1), c(x1, y0, z1), c(x1, y1, z1), c(x0, y1, z1)])],
            vec![self.ring(&[c(x0, y0, z0), c(x1, y0, z0), c(x1, y0, z1), c(x0, y0, z1)])],
            vec![self.ring(&[c(x1, y0, z0), c(x1, y1, z0), c(x1, y1, z1), c(x1, y0, z1)])],
            vec![self.ring(&[c(x1, y1, z0), c(x0, y1, z0), c(x0, y1, z1), c(x1, y1, z1)])],
            vec![self.ring(&[c(x0, y1, z0), c(x0, y0, z0), c(x0, y0, z1), c(x0, y1, z1)])],
        ]
    }
    /// The gable house of 10 x 8 m (walls 6 m, ridge 9 m along x at y = 4) at (ox, oy) as three
    /// MultiSurfaces (ground, walls, roofs), the split of many LoD2 exports; no semantics.
    fn gable(&mut self, ox: f64, oy: f64) -> Vec<Value> {
        let c = |x: f64, y: f64, z: f64| [ox + x, oy + y, z];
        let ground = vec![vec![self.ring(&[
            c(0., 0., 0.),
            c(0., 8., 0.),
            c(10., 8., 0.),
            c(10., 0., 0.),
        ])]];
        let walls = vec![
            vec![self.ring(&[c(0., 0., 0.), c(10., 0., 0.), c(10., 0., 6.), c(0., 0., 6.)])],
            vec![self.ring(&[c(10., 8., 0.), c(0., 8., 0.), c(0., 8., 6.), c(10., 8., 6.)])],
            vec![self.ring(&[
                c(0., 8., 0.),
                c(0., 0., 0.),
                c(0., 0., 6.),
                c(0., 4., 9.),
                c(0., 8., 6.),
            ])],
            vec![self.ring(&[
                c(10., 0., 0.),
                c(10., 8., 0.),
                c(10., 8., 6.),
                c(10., 4., 9.),
                c(10., 0., 6.),
            ])],
        ];
        let roofs = vec![
            vec![self.ring(&[c(0., 0., 6.), c(10., 0., 6.), c(10., 4., 9.), c(0., 4., 9.)])],
            vec![self.ring(&[c(10., 8., 6.), c(0., 8., 6.), c(0., 4., 9.), c(10., 4., 9.)])],
        ];
        [ground, walls, roofs]
            .into_iter()
            .map(|b| json!({"type": "MultiSurface", "lod": "2.2", "boundaries": b}))
            .collect()
    }
    /// A 30 x 30 m block 12 m tall with a 10 x 10 m courtyard: flat roof and ground with a hole.
    fn courtyard(&mut self, ox: f64, oy: f64) -> Value {
        let c = |x: f64, y: f64, z: f64| [ox + x, oy + y, z];
        let sq = |s: &mut City, a: f64, b: f64, z: f64, rev: bool| {
            let mut p = vec![c(a, a, z), c(b, a, z), c(b, b, z), c(a, b, z)];
            if rev {
                p.reverse();
            }
            s.ring(&p)
        };
        let mut shell = vec![
            vec![
                sq(self, 0.0, 30.0, 12.0, false),
                sq(self, 10.0, 20.0, 12.0, true),
            ],
            vec![
                sq(self, 0.0, 30.0, 0.0, true),
                sq(self, 10.0, 20.0, 0.0, false),
            ],
        ];
        for (a, b) in [(0.0, 30.0), (10.0, 20.0)] {
            let corners = [c(a, a, 0.), c(b, a, 0.), c(b, b, 0.), c(a, b, 0.)];
            for i in 0..4 {
                let (p, q) = (corners[i], corners[(i + 1) % 4]);
                shell.push(vec![self.ring(&[
                    p,
                    q,
                    [q[0], q[1], 12.0],
                    [p[0], p[1], 12.0],
                ])]);
            }
        }
        json!({"type": "Solid", "lod": "2", "boundaries": [shell]})
    }
}

fn city_json(version: &str) -> Value {
    let mut c = City::default();
    let mut house = c.gable(0.0, 0.0);
    let lod1 = c.box_surfaces([0.0, 0.0, 0.0], [10.0, 8.0, 9.0]);
    house.push(json!({"type": "Solid", "lod": "1", "boundaries": [lod1]}));
    let annex = c.box_surfaces([10.0, 0.0, 0.0], [14.0, 4.0, 4.0]);
    let court = c.courtyard(40.0, 0.0);
    let bad = vec![vec![vec![0usize, 1, 99_999]]];
    let mut v = json!({
        "type": "CityJSON",
        "version": version,
        "transform": {"scale": [0.001, 0.001, 0.001], "translate": [500_000.0, 5_400_000.0, 500.0]},
        "metadata": {"referenceSystem": "https://www.opengis.net/def/crs/EPSG/0/25832"},
        "CityObjects": {
            "A": {"type": "Building", "geometry": house, "children": ["A-annex"]},
            "A-annex": {"type": "BuildingPart", "parents": ["A"],
                "geometry": [{"type": "Solid", "lod": "1", "boundaries": [annex]}]},
            "C": {"type": "Building", "geometry": [court]},
            "G": {"type": "Building", "geometry": [{"type": "GeometryInstance", "template": 0,
                "boundaries": [0], "transformationMatrix": [1,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1]}]},
            "bad": {"type": "Building", "geometry": [{"type": "MultiSurface", "lod": "2", "boundaries": bad}]},
            "road": {"type": "Road", "geometry": []}
        },
    });
    let verts: Vec<Value> = c
        .verts
        .iter()
        .map(|p| {
            json!([
                (p[0] * 1000.0).round() as i64,
                (p[1] * 1000.0).round() as i64,
                (p[2] * 1000.0).round() as i64
            ])
        })
        .collect();
    v["vertices"] = Value::Array(verts);
    if version == "1.0" {
        // CityJSON 1.0 writes the LoD as a number.
        for o in v["CityObjects"].as_object_mut().unwrap().values_mut() {
            for g in o["geometry"].as_array_mut().unwrap() {
                if let Some(l) = g.get("lod").and_then(Value::as_str).map(str::to_owned) {
                    g["lod"] = json!(l.parse::<f64>().unwrap());
                }
            }
        }
    }
    v
}

fn tmp(name: &str, text: &str) -> PathBuf {
    let p = std::env::temp_dir().join(format!("cellnav_mesh_{}_{name}", std::process::id()));
    std::fs::write(&p, text).unwrap();
    p
}

/// Checks the synthetic city as read: the house (with its annex merged) and the courtyard block.
fn check_city(m: &Map, lod1: bool) {
    assert_eq!(m.buildings.len(), 2, "{:?}", m.skipped);
    let a = m.buildings.iter().find(|b| b.id == "A").unwrap();
    let c = m.buildings.iter().find(|b| b.id == "C").unwrap();
    // Local frame: the centre of all vertices' extent (x 0..70, y 0..30 in source metres).
    let at = |p: [f64; 3]| [p[0] - 35.0, p[1] - 15.0, p[2] + 500.0];
    assert!(a.contains(at([12.0, 2.0, 3.0])), "annex merged into A");
    assert!(a.contains(at([5.0, 4.0, 8.5])));
    assert_eq!(
        a.contains(at([5.0, 1.0, 8.5])),
        lod1,
        "above the sloped roof, under the LoD1 box"
    );
    assert!(c.contains(at([45.0, 5.0, 6.0])));
    assert!(!c.contains(at([55.0, 15.0, 6.0])), "courtyard");
    assert_eq!(m.skipped.not_building, 1);
    assert_eq!(m.skipped.unsupported_geometry, 1);
    assert!(m.skipped.bad_surfaces >= 1);
}

#[test]
fn cityjson_versions_geometry_types_parts_lods_and_seq() {
    for version in ["1.0", "1.1", "2.0"] {
        let text = city_json(version).to_string();
        let m = Map::parse(Path::new("city.json"), &text, None).unwrap();
        check_city(&m, false);
        let a = m.buildings.iter().find(|b| b.id == "A").unwrap();
        assert!(matches!(a.shape, Shape::Mesh(_)));
        let roofs = a
            .faces(0)
            .iter()
            .filter(|f| {
                matches!(
                    f.kind,
                    planner::building::FaceKind::Surface {
                        class: SurfaceClass::Roof,
                        ..
                    }
                )
            })
            .count();
        assert_eq!(roofs, 3, "two slopes and the annex's flat roof");
        // The courtyard block is a prism with a hole.
        let c = m.buildings.iter().find(|b| b.id == "C").unwrap();
        assert_eq!(c.shape, Shape::Prism);
        assert_eq!(c.footprint.rings.len(), 2);
        let v = m.vertical_reference();
        assert!(v.contains("EPSG:25832"), "{v}");
    }
    let text = city_json("2.0").to_string();
    let opts = LoadOptions {
        lod: Some("1".into()),
        ..Default::default()
    };
    let m = Map::parse_with(Path::new("city.json"), &text, &opts).unwrap();
    assert_eq!(m.skipped.lod_missing, 3, "C, G and bad have no LoD1");
    assert_eq!(m.buildings.len(), 1);
    let a = &m.buildings[0];
    let at = |p: [f64; 3]| [p[0] - 7.0, p[1] - 4.0, p[2] + 500.0];
    assert!(a.contains(at([5.0, 1.0, 8.5])), "LoD1 box");
    // CityJSONSeq: a header line, then one CityJSONFeature per building with its own vertices.
    let full = city_json("2.0");
    let mut lines = vec![
        json!({"type": "CityJSON", "version": "2.0", "transform": full["transform"],
        "metadata": full["metadata"], "CityObjects": {}, "vertices": []})
        .to_string(),
    ];
    for root in [
        vec!["A", "A-annex"],
        vec!["C"],
        vec!["G"],
        vec!["bad"],
        vec!["road"],
    ] {
        let mut objs = serde_json::Map::new();
        for id in &root {
            objs.insert(id.to_string(), full["CityObjects"][id].clone());
        }
        lines.push(
            json!({"type": "CityJSONFeature", "id": root[0], "CityObjects": objs,
            "vertices": full["vertices"]})
            .to_string(),
        );
    }
    let seq = lines.join("\n");
    let p = tmp("city.city.jsonl", &seq);
    let m = Map::load(&p, None).unwrap();
    check_city(&m, false);
}

#[test]
fn broken_cityjson_is_repaired_or_counted_never_a_panic() {
    let base = city_json("2.0");
    let mut cases: Vec<Value> = Vec::new();
    // A non-planar face, a degenerate one and a duplicate in the house's roof MultiSurface.
    let mut v = base.clone();
    let n = v["vertices"].as_array().unwrap().len();
    v["vertices"].as_array_mut().unwrap().extend([
        json!([0, 0, 20000]),
        json!([10000, 0, 20000]),
        json!([10000, 8000, 25000]),
        json!([0, 8000, 20000]),
    ]);
    let roofs = &mut v["CityObjects"]["A"]["geometry"][2]["boundaries"];
    let first = roofs[0].clone();
    roofs.as_array_mut().unwrap().push(first);
    roofs
        .as_array_mut()
        .unwrap()
        .push(json!([[n, n + 1, n + 2, n + 3]]));
    roofs.as_array_mut().unwrap().push(json!([[n, n, n + 1]]));
    let m = Map::parse(Path::new("broken.city.json"), &v.to_string(), None).unwrap();
    assert_eq!(m.skipped.duplicate_faces, 1, "{:?}", m.skipped);
    assert_eq!(m.skipped.non_planar_split, 1);
    assert_eq!(m.skipped.degenerate_faces, 1);
    cases.push(v);
    // Truncated boundaries, wrong nesting, a string index, huge coordinates, a parent cycle.
    let mut v = base.clone();
    v["CityObjects"]["A"]["geometry"][0]["boundaries"] = json!([[[1, 2]]]);
    v["CityObjects"]["C"]["geometry"][0]["boundaries"] = json!([[["x"]]]);
    cases.push(v);
    let mut v = base.clone();
    v["vertices"][0] = json!([1e300, 0, 0]);
    v["CityObjects"]["A-annex"]["parents"] = json!(["A-annex"]);
    cases.push(v);
    let mut v = base.clone();
    v["version"] = json!("0.9");
    cases.push(v);
    for (i, c) in cases.iter().enumerate() {
        let r = Map::parse(Path::new("broken.city.json"), &c.to_string(), None);
        if let Err(e) = r {
            assert!(e.to_string().contains("broken.city.json"), "case {i}: {e}");
        }
    }
    let e = Map::parse(
        Path::new("seq.city.jsonl"),
        "{\"type\":\"CityJSON\",\"version\":\"2.0\"}\n{\"type\":\"Feature\"}",
        None,
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("seq.city.jsonl") && e.contains("CityJSONFeature"),
        "{e}"
    );
}

fn cellnav() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_cellnav"))
}

#[test]
fn munich_plan_grid_starts_at_the_ground_and_warns_on_a_grid_under_it() {
    let Some(s) = common::shared() else { return };
    let Some(m) = munich() else { return };
    let g = m.ground_m();
    let dir = std::env::temp_dir().join(format!("cellnav_mesh_plan_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let towers = dir.join("towers.csv");
    std::fs::write(
        &towers,
        format!(
            "pci,x_m,y_m,z_m\n1,180,60,{:.1}\n2,-150,-170,{:.1}\n",
            g + 45.0,
            g + 35.0
        ),
    )
    .unwrap();
    let map = s.join("maps/munich_lod2.city.json");
    let run = |extra: &[&str], z: f64, out: &Path| {
        let o = cellnav()
            .args(["plan", "--map"])
            .arg(&map)
            .arg("--towers")
            .arg(&towers)
            .args(["--start", &format!("-90,-90,{z:.1}")])
            .args(["--target", &format!("90,90,{z:.1}")])
            .args(["--resolution", "4"])
            .args(extra)
            .arg("--out")
            .arg(out)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        assert!(o.status.success(), "{err}");
        let sum: Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        (sum, err)
    };
    let (sum, _) = run(&[], g + 30.0, &dir.join("a"));
    assert!(
        (sum["bounds"][2].as_f64().unwrap() - g).abs() < 1e-9,
        "{sum}"
    );
    assert!((sum["bounds"][5].as_f64().unwrap() - g - 60.0).abs() < 1e-9);
    assert!(sum["warnings"].as_array().unwrap().is_empty(), "{sum}");
    assert!(sum["vertical_reference"]
        .as_str()
        .unwrap()
        .contains("31468"));
    // A 0..60 m grid lies under every building of this map: it plans, and says so with the numbers.
    let (sum, err) = run(
        &["--bounds", "-100,-100,0,100,100,60"],
        30.0,
        &dir.join("b"),
    );
    let w = sum["warnings"].as_array().unwrap();
    assert!(w.len() >= 3, "{sum}");
    assert!(
        w[0].as_str().unwrap().contains("meets no building"),
        "{w:?}"
    );
    assert!(err.contains("below the map's ground"), "{err}");
}

#[test]
fn munich_sloped_roofs_get_volumes_and_exact_tau_refines_them() {
    let Some(m) = munich() else { return };
    let g = m.ground_m();
    let e = m.extent();
    let grid = Grid::new([e[0], e[1], g, e[3], e[4], g + 30.0], 3.0).unwrap();
    let index = BuildingIndex::new(&m.buildings);
    let tw = towers();
    let faces = table::faces(&m.buildings);
    let (vols, stats) = table::volumes(&m.buildings, &index, &faces, &tw, &grid, 25.0);
    let sloped = vols
        .iter()
        .filter(|v| {
            let f = &faces[v.face];
            f.normal[2] > planner::mesh::WALL_NZ && f.normal[2] < 0.99
        })
        .count();
    let walls = vols
        .iter()
        .filter(|v| faces[v.face].normal[2].abs() < planner::mesh::WALL_NZ)
        .count();
    eprintln!("munich volumes: {stats:?}; on sloped roofs {sloped}, on walls {walls}");
    assert!(sloped > 20 && walls > 20, "{sloped} {walls}");
    let hull = table::build(&m.buildings, &index, grid, &tw, &PlannerConfig::default()).unwrap();
    let cfg = PlannerConfig {
        multipath: planner::config::MultipathMode::HullExact,
        ..Default::default()
    };
    let exact = table::build(&m.buildings, &index, grid, &tw, &cfg).unwrap();
    let (mut nh, mut ne, mut outside) = (0, 0, 0);
    for i in 0..hull.grid.len() {
        nh += hull.multipath(i).count_ones();
        ne += exact.multipath(i).count_ones();
        outside += (exact.multipath(i) & !hull.multipath(i)).count_ones();
    }
    eprintln!("munich multipath labels: hull {nh}, hull + exact tau {ne}");
    assert_eq!(outside, 0);
    assert!(ne > 0 && ne < nh, "{ne} {nh}");
}

#[test]
fn munich_scenario_replays_at_measurement_level() {
    if common::shared().is_none() {
        return;
    }
    let out = std::env::temp_dir().join(format!("cellnav_mesh_replay_{}", std::process::id()));
    let o = cellnav()
        .arg("replay")
        .arg(common::workspace_root().join("scenarios/munich.toml"))
        .args([
            "--runs",
            "2",
            "--signal-runs",
            "0",
            "--log",
            "warn",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    for p in ["shortest", "planned"] {
        let len = r["paths"][p]["length_m"].as_f64().unwrap();
        let rmse = r["paths"][p]["rmse_2d_m"].as_f64().unwrap();
        // The diagonal of the 224 x 216 m crossing is 311 m; errors of a few metres, not tens.
        assert!(
            (300.0..400.0).contains(&len) && rmse < 5.0,
            "{p}: {len} {rmse}"
        );
    }
}

/// What broke: the CityJSON reader chained footprint edges in hash order, so two loads of one map gave
/// footprint rings starting at different vertices, the tracer's faces numbered differently from run to
/// run, and one receiver's inside-a-building answer flipped between runs of the channel bench.
#[test]
fn cityjson_loads_are_identical_from_one_load_to_the_next() {
    let Some(s) = common::shared() else { return };
    for map in ["maps/munich_lod2.city.json", "maps/delft.city.json"] {
        let a = Map::load(&s.join(map), None).unwrap();
        for _ in 0..3 {
            let b = Map::load(&s.join(map), None).unwrap();
            assert_eq!(a.buildings.len(), b.buildings.len(), "{map}");
            for (i, (x, y)) in a.buildings.iter().zip(&b.buildings).enumerate() {
                assert!(
                    x == y,
                    "{map}: building {i} differs between two loads of the same file"
                );
            }
        }
    }
}

/// `[map] lod` in a scenario picks the CityJSON LoD as `cellnav plan --lod` does; a LoD the file lacks is an
/// error naming the key.
#[test]
fn scenario_map_lod_chooses_the_cityjson_lod() {
    let city = tmp("lod_city.json", &city_json("2.0").to_string());
    let scenario = |lod: &str| {
        format!(
            r#"name = "lod"
[map]
file = "{}"
{lod}

[[towers]]
pci = 1
position = [0.0, 60.0, 530.0]

[base]
position = [-30.0, 40.0, 512.0]

[flight]
start = [-50.0, -30.0, 505.0]
target = [50.0, 30.0, 505.0]
altitude_m = [500.0, 530.0]
speed_mps = 10.0

[grid]
resolution_m = 2.0
bounds_xy = [-60.0, -40.0, 60.0, 40.0]
"#,
            city.display()
        )
    };
    let load = |name: &str, lod: &str| {
        cellnav::replay::scenario::Scenario::load(&tmp(name, &scenario(lod)))
    };
    // Above the sloped LoD2 roof, under the LoD1 box; the local frame is centred on the buildings read (LoD1:
    // house A alone, 14 x 8 m; LoD2: A and the courtyard block, 70 x 30 m).
    let house = |s: &cellnav::replay::scenario::Scenario, centre: [f64; 2]| {
        let probe = [5.0 - centre[0], 1.0 - centre[1], 508.5];
        s.map
            .buildings
            .iter()
            .find(|b| b.id == "A")
            .unwrap()
            .contains(probe)
    };
    let lod1 = load("lod1.toml", "lod = \"1\"").unwrap();
    assert_eq!(lod1.map.buildings.len(), 1);
    assert!(house(&lod1, [7.0, 4.0]), "LoD1 box");
    let lod2 = load("lod2.toml", "lod = \"2\"").unwrap();
    assert!(!house(&lod2, [35.0, 15.0]), "LoD2 roof");
    let default = load("lod_default.toml", "").unwrap();
    assert_eq!(default.map.buildings.len(), 2);
    assert!(!house(&default, [35.0, 15.0]), "highest LoD by default");
    let e = load("lod3.toml", "lod = \"3\"").unwrap_err().to_string();
    assert!(e.contains("map.file"), "{e}");
}
