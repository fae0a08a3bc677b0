//! The replay's ray tracer (the channel crate, on scenes built from planner maps by
//! `cellnav::replay::world`): image-method geometry on single boxes, blocking, penetration, roofs and
//! ground, agreement with the planner's tau, second-order reflections, UTD diffraction continuity, field
//! polarisation, and on the real Delft map every path of six towers to a few hundred points checked
//! against the face and the building index.

#![allow(clippy::unwrap_used)]

use crate::common;

use cellnav::replay::world::{scene_from_map, Permittivity};
use channel::{
    excess_length_m, fresnel_coefficient, PathKind, Polarimetry, Polarisation, RayOptions, RayPath,
    RayTracer, SceneMaterial, TxPolarisation, GROUND_ID,
};
use num_complex::Complex64;
use planner::building::{dot, norm, sub, Building, Face, FaceKind, Material};
use planner::index::{BuildingIndex, Scratch};
use planner::map::{Frame, Map, SkipCounts};
use planner::polygon::Footprint;
use std::sync::Arc;

/// The planner's probe off a face before its legs are tested against the planner's own index, metres.
const FACE_PROBE_M: f64 = planner::multipath::FACE_PROBE_M;

fn plane_distance(face: &Face, p: [f64; 3]) -> f64 {
    dot(face.normal, sub(p, face.origin))
}

fn tracer_of(m: &Map, opts: RayOptions) -> RayTracer {
    RayTracer::new(
        Arc::new(scene_from_map(m, Permittivity::Real, None).unwrap()),
        opts,
    )
}

fn tracer_with_ground(m: &Map, opts: RayOptions, eps: f64) -> RayTracer {
    let g = SceneMaterial {
        name: "ground".into(),
        permittivity: Complex64::new(eps, 0.0),
    };
    RayTracer::new(
        Arc::new(scene_from_map(m, Permittivity::Real, Some((0.0, g))).unwrap()),
        opts,
    )
}

/// The planner's faces of every building in scene order (the scene's face ids index this).
fn planner_faces(m: &Map) -> Vec<Face> {
    m.buildings
        .iter()
        .enumerate()
        .flat_map(|(bi, b)| b.faces(bi))
        .collect()
}

const CARRIER_HZ: f64 = 2.1e9;

fn boxed(min: [f64; 3], max: [f64; 3], material: Material) -> Building {
    Building {
        id: format!("{min:?}"),
        footprint: Footprint::new(vec![vec![
            [min[0], min[1]],
            [max[0], min[1]],
            [max[0], max[1]],
            [min[0], max[1]],
        ]])
        .unwrap(),
        z_min: min[2],
        z_max: max[2],
        material,
        shape: planner::building::Shape::Prism,
    }
}

fn map(buildings: Vec<Building>) -> Map {
    Map {
        buildings,
        frame: Frame::Local,
        skipped: SkipCounts::default(),
    }
}

fn trace(m: &Map, opts: RayOptions, tx: [f64; 3], rx: [f64; 3]) -> Vec<RayPath> {
    let rt = tracer_of(m, opts);
    let mut out = Vec::new();
    rt.trace(tx, rx, &mut out);
    out
}

fn reflections(paths: &[RayPath]) -> Vec<&RayPath> {
    paths
        .iter()
        .filter(|p| p.kind == PathKind::Specular)
        .collect()
}

fn free_space(l: f64) -> f64 {
    299_792_458.0 / CARRIER_HZ / (4.0 * std::f64::consts::PI * l)
}

/// A wall at x = 10 (a slab 10..12 m thick in x, long in y, 30 m high) west of tx and rx.
fn wall_map() -> Map {
    map(vec![boxed(
        [10.0, -50.0, 0.0],
        [12.0, 50.0, 30.0],
        Material::Concrete,
    )])
}

#[test]
fn single_wall_reflection_length_is_image_distance_and_point_is_on_the_wall() {
    let m = wall_map();
    let (tx, rx) = ([0.0, -20.0, 10.0], [2.0, 20.0, 5.0]);
    let paths = trace(&m, RayOptions::new(CARRIER_HZ), tx, rx);
    assert_eq!(paths[0].kind, PathKind::Los, "{paths:?}");
    assert!((paths[0].length_m - norm(sub(rx, tx))).abs() < 1e-9);
    assert!((paths[0].gain.re - free_space(paths[0].length_m)).abs() < 1e-15);
    let r = reflections(&paths);
    assert_eq!(r.len(), 1, "one wall faces both: {paths:?}");
    let image = [20.0, -20.0, 10.0];
    assert!((r[0].length_m - norm(sub(image, rx))).abs() < 1e-9);
    let q = r[0].first_point().unwrap();
    assert!(
        (q[0] - 10.0).abs() < 1e-9,
        "specular point off the plane: {q:?}"
    );
    assert!(q[1] > -50.0 && q[1] < 50.0 && q[2] > 0.0 && q[2] < 30.0);
    // Specular: equal angles, so the unfolded length is the sum of the legs.
    let legs = norm(sub(q, tx)) + norm(sub(rx, q));
    assert!((legs - r[0].length_m).abs() < 1e-9);
    // Gain: free space over the unfolded length times Fresnel at the incidence angle.
    let cos_i = (10.0 + 8.0) / r[0].length_m;
    let want = fresnel_coefficient(5.24, cos_i, Polarisation::Average) * free_space(r[0].length_m);
    assert!((r[0].gain - want).norm() < 1e-15, "{} vs {want}", r[0].gain);
    let f = &planner_faces(&m)[r[0].ids[0] as usize];
    assert!(matches!(f.kind, FaceKind::Wall { .. }));
    assert!((f.normal[0] + 1.0).abs() < 1e-12, "the west wall: {f:?}");
}

#[test]
fn los_blocked_by_a_box_between_and_penetration_attenuates_it() {
    let m = map(vec![boxed(
        [-5.0, -5.0, 0.0],
        [5.0, 5.0, 20.0],
        Material::Brick,
    )]);
    let (tx, rx) = ([-30.0, 0.0, 10.0], [30.0, 0.0, 10.0]);
    let paths = trace(&m, RayOptions::new(CARRIER_HZ), tx, rx);
    assert!(
        paths
            .iter()
            .all(|p| !matches!(p.kind, PathKind::Los | PathKind::Penetrating { .. })),
        "{paths:?}"
    );
    let opts = RayOptions {
        penetration_loss_db: Some(15.0),
        ..RayOptions::new(CARRIER_HZ)
    };
    let paths = trace(&m, opts, tx, rx);
    assert_eq!(paths[0].kind, PathKind::Penetrating { buildings: 1 });
    let want = free_space(60.0) * 10f64.powf(-15.0 / 20.0);
    assert!((paths[0].gain.re - want).abs() < 1e-15);
    // Over the roof the same pair is in LOS.
    let paths = trace(&m, opts, [-30.0, 0.0, 25.0], [30.0, 0.0, 22.0]);
    assert_eq!(paths[0].kind, PathKind::Los);
}

#[test]
fn two_boxes_in_line_count_two_penetrations() {
    let m = map(vec![
        boxed([-15.0, -5.0, 0.0], [-10.0, 5.0, 20.0], Material::Brick),
        boxed([10.0, -5.0, 0.0], [15.0, 5.0, 20.0], Material::Brick),
    ]);
    let opts = RayOptions {
        penetration_loss_db: Some(10.0),
        ..RayOptions::new(CARRIER_HZ)
    };
    let paths = trace(&m, opts, [-30.0, 0.0, 10.0], [30.0, 0.0, 10.0]);
    assert_eq!(paths[0].kind, PathKind::Penetrating { buildings: 2 });
    assert!((paths[0].gain.re - free_space(60.0) * 0.1).abs() < 1e-15);
}

#[test]
fn reflection_dropped_when_its_point_misses_the_face() {
    // A short wall (y in -5..5): the specular point of this pair is at y = 0 -> hit; shifting both points
    // north by 20 m puts it at y = 20, past the wall's end -> no reflection.
    let m = map(vec![boxed(
        [10.0, -5.0, 0.0],
        [12.0, 5.0, 30.0],
        Material::Brick,
    )]);
    let opts = RayOptions::new(CARRIER_HZ);
    assert_eq!(
        reflections(&trace(&m, opts, [0.0, -10.0, 10.0], [0.0, 10.0, 10.0])).len(),
        1
    );
    assert!(reflections(&trace(&m, opts, [0.0, 10.0, 10.0], [0.0, 30.0, 10.0])).is_empty());
    // Above the wall's top: the specular point height is 35 m > 30 m.
    assert!(reflections(&trace(&m, opts, [0.0, -10.0, 35.0], [0.0, 10.0, 35.0])).is_empty());
}

#[test]
fn point_behind_the_face_gets_no_reflection() {
    // rx beside the slab (y > 50) but behind the west wall's plane (x > 10): no face has both in front.
    let m = wall_map();
    let opts = RayOptions::new(CARRIER_HZ);
    let tx = [0.0, 0.0, 10.0];
    let behind = trace(&m, opts, tx, [15.0, 60.0, 10.0]);
    assert!(reflections(&behind).is_empty(), "{behind:?}");
    // Control: the same height and y, in front of the west wall (x < 10), is reflected at y = 40.
    let front = trace(&m, opts, tx, [5.0, 60.0, 10.0]);
    let r = reflections(&front);
    assert_eq!(r.len(), 1, "{front:?}");
    assert!((r[0].first_point().unwrap()[1] - 40.0).abs() < 1e-9);
}

#[test]
fn excess_length_equals_the_planners_tau() {
    let m = map(vec![boxed(
        [10.0, -40.0, 0.0],
        [30.0, 40.0, 25.0],
        Material::Brick,
    )]);
    let rt = tracer_of(&m, RayOptions::new(CARRIER_HZ));
    let faces = m.buildings[0].faces(0);
    let tx = [-80.0, -60.0, 30.0];
    let mut out = Vec::new();
    let mut n = 0;
    for k in 0..40 {
        let rx = [
            -5.0 - k as f64,
            -30.0 + 2.0 * k as f64,
            5.0 + 0.4 * k as f64,
        ];
        rt.trace(tx, rx, &mut out);
        for r in reflections(&out) {
            let face = r.ids[0] as usize;
            let (img, _) = planner::multipath::image(&faces[face], tx);
            let tau = norm(sub(img, rx)) - norm(sub(tx, rx));
            assert!((excess_length_m(r, tx, rx) - tau).abs() < 1e-9);
            assert!(tau >= 0.0);
            n += 1;
        }
    }
    assert!(n >= 20, "only {n} reflections");
}

#[test]
fn roof_reflects_for_a_uav_above_and_not_for_points_below_it() {
    let m = map(vec![boxed(
        [-20.0, -20.0, 0.0],
        [20.0, 20.0, 15.0],
        Material::Concrete,
    )]);
    let (tx, rx) = ([-40.0, 0.0, 40.0], [20.0, 0.0, 40.0]);
    let paths = trace(&m, RayOptions::new(CARRIER_HZ), tx, rx);
    let roof: Vec<_> = reflections(&paths)
        .into_iter()
        .filter(|r| r.first_point().unwrap()[2] == 15.0)
        .collect();
    assert_eq!(roof.len(), 1, "{paths:?}");
    let img = [-40.0, 0.0, 15.0 - 25.0];
    assert!((roof[0].length_m - norm(sub(img, rx))).abs() < 1e-9);
    let q = roof[0].first_point().unwrap();
    assert!((q[0] + 10.0).abs() < 1e-9 && q[1].abs() < 1e-9, "{q:?}");
    // Receiver below the roof: the roof cannot reflect to it.
    let below = trace(&m, RayOptions::new(CARRIER_HZ), tx, [30.0, 0.0, 10.0]);
    assert!(reflections(&below)
        .iter()
        .all(|r| r.first_point().unwrap()[2] != 15.0));
}

#[test]
fn reflection_with_a_blocked_leg_is_dropped_or_kept_attenuated() {
    // Reflector at x = 10; a low box at x in [4, 6], y in [-12, -8] sits across the tx -> wall leg only.
    let m = map(vec![
        boxed([10.0, -50.0, 0.0], [12.0, 50.0, 30.0], Material::Brick),
        boxed([4.0, -14.0, 0.0], [6.0, -8.0, 20.0], Material::Brick),
    ]);
    let (tx, rx) = ([0.0, -20.0, 10.0], [0.0, 20.0, 10.0]);
    let dropped = trace(&m, RayOptions::new(CARRIER_HZ), tx, rx);
    assert!(reflections(&dropped).is_empty(), "{dropped:?}");
    let opts = RayOptions {
        blocked_reflections: true,
        penetration_loss_db: Some(12.0),
        ..RayOptions::new(CARRIER_HZ)
    };
    let kept = trace(&m, opts, tx, rx);
    let r = reflections(&kept);
    assert_eq!(r.len(), 1, "{kept:?}");
    let clear = trace(&map(vec![m.buildings[0].clone()]), opts, tx, rx);
    let c = reflections(&clear)[0].gain;
    let ratio = r[0].gain.norm() / c.norm();
    assert!((ratio - 10f64.powf(-12.0 / 20.0)).abs() < 1e-12, "{ratio}");
}

#[test]
fn ground_reflection_off_open_ground_only() {
    let m = wall_map();
    let rt = tracer_with_ground(&m, RayOptions::new(CARRIER_HZ), 15.0);
    let (tx, rx) = ([-100.0, 0.0, 30.0], [0.0, 0.0, 20.0]);
    let mut out = Vec::new();
    rt.trace(tx, rx, &mut out);
    let g: Vec<_> = out.iter().filter(|p| p.label() == "ground").collect();
    assert_eq!(g.len(), 1, "{out:?}");
    assert!((g[0].length_m - (100f64.powi(2) + 50f64.powi(2)).sqrt()).abs() < 1e-9);
    // Ground reflections at grazing-ish incidence keep most of the field.
    assert!(g[0].gain.norm() / free_space(g[0].length_m) > 0.3);
    // Sorted by length after the LOS.
    assert_eq!(out[0].kind, PathKind::Los);
    assert!(out[1..].windows(2).all(|w| w[0].length_m <= w[1].length_m));
    // A specular point under the building: none.
    rt.trace([0.0, 0.0, 40.0], [22.0, 0.0, 40.0], &mut out);
    assert!(out.iter().all(|p| p.label() != "ground"), "{out:?}");
}

#[test]
fn polarisation_changes_only_the_reflection_coefficient() {
    let m = wall_map();
    let (tx, rx) = ([0.0, -20.0, 10.0], [2.0, 20.0, 5.0]);
    let mut gains = Vec::new();
    for pol in [Polarisation::Te, Polarisation::Tm, Polarisation::Average] {
        let opts = RayOptions {
            polarimetry: Polarimetry::Scalar(pol),
            ..RayOptions::new(CARRIER_HZ)
        };
        let p = trace(&m, opts, tx, rx);
        gains.push(reflections(&p)[0].gain);
    }
    let rms = ((gains[0].norm_sqr() + gains[1].norm_sqr()) / 2.0).sqrt();
    assert!((gains[2].norm() - rms).abs() < 1e-15);
    assert!(gains[0] != gains[1]);
}

#[test]
fn invalid_options_are_named() {
    let m = wall_map();
    let scene = Arc::new(scene_from_map(&m, Permittivity::Real, None).unwrap());
    let e = RayTracer::try_new(scene.clone(), RayOptions::new(f64::NAN)).unwrap_err();
    assert!(e.to_string().contains("carrier_hz"), "{e}");
    let e = RayTracer::try_new(
        scene.clone(),
        RayOptions {
            max_order: channel::MAX_ORDER as u8 + 1,
            ..RayOptions::new(CARRIER_HZ)
        },
    )
    .unwrap_err();
    assert!(e.to_string().contains("max_order"), "{e}");
    let e = RayTracer::try_new(
        scene.clone(),
        RayOptions {
            penetration_loss_db: Some(-3.0),
            ..RayOptions::new(CARRIER_HZ)
        },
    )
    .unwrap_err();
    assert!(e.to_string().contains("penetration_loss_db"), "{e}");
    // Sionna RT's wedge coefficient needs reflection matrices: field polarimetry only.
    let e = RayTracer::try_new(
        scene,
        RayOptions {
            diffraction: true,
            diffraction_coefficients: channel::DiffractionCoefficients::SionnaRt,
            ..RayOptions::new(CARRIER_HZ)
        },
    )
    .unwrap_err();
    assert!(e.to_string().contains("diffraction_coefficients"), "{e}");
    // Coincident tx and rx: finite gains, no panic.
    let p = trace(&m, RayOptions::new(CARRIER_HZ), [0.0; 3], [0.0; 3]);
    assert!(p.iter().all(|p| p.gain.norm().is_finite()));
}

#[test]
fn delft_every_reflection_lies_on_its_face_with_both_legs_clear() {
    let Some(s) = common::shared() else { return };
    let m = Map::load(&s.join("maps/delft.city.json"), None).unwrap();
    let rt = tracer_of(&m, RayOptions::new(CARRIER_HZ));
    let pf = planner_faces(&m);
    let idx = BuildingIndex::new(&m.buildings);
    let mut sc = Scratch::default();
    let e = m.extent();
    let ground = e[2];
    // Receivers on a 20 x 15 lattice, outside buildings, at heights among the Delft roofs (0.8-8.6 m) and
    // above them.
    let mut points = Vec::new();
    for i in 0..20 {
        for j in 0..15 {
            for z in [1.5, 3.0, 5.0, 20.0] {
                let p = [
                    e[0] + (e[3] - e[0]) * (i as f64 + 0.5) / 20.0,
                    e[1] + (e[4] - e[1]) * (j as f64 + 0.5) / 15.0,
                    ground + z,
                ];
                if m.building_at(p).is_none() {
                    points.push(p);
                }
            }
        }
    }
    assert!(points.len() > 300, "{}", points.len());
    let (mut n_refl, mut n_los, mut n_roof, mut calls) = (0usize, 0usize, 0usize, 0usize);
    let mut n_blocked_with_refl = 0usize;
    let mut out = Vec::new();
    let t0 = std::time::Instant::now();
    for tw in common::delft_towers() {
        for &p in &points {
            rt.trace(tw.pos, p, &mut out);
            calls += 1;
            let blocked = idx.segment_blocked(&m.buildings, tw.pos, p, &mut sc);
            assert_eq!(
                out.first().map(|f| f.kind) == Some(PathKind::Los),
                !blocked,
                "LOS flag wrong for tower {:?} -> {p:?}",
                tw.pos
            );
            n_los += !blocked as usize;
            let refl = &out[usize::from(!blocked)..];
            n_blocked_with_refl += (blocked && !refl.is_empty()) as usize;
            assert!(refl.windows(2).all(|w| w[0].length_m <= w[1].length_m));
            for r in refl {
                assert!(
                    r.kind == PathKind::Specular && r.order == 1,
                    "unexpected path {r:?}"
                );
                let f = &pf[r.ids[0] as usize];
                let building = f.building;
                let q = r.first_point().unwrap();
                assert!(plane_distance(f, q).abs() < 1e-6, "{q:?} off plane {f:?}");
                // On the face: inside the wall's rectangle or the roof's footprint (tiny tolerance).
                let b = &m.buildings[building];
                assert!(b.face_contains(f, q), "{q:?} not on {f:?}");
                assert!(plane_distance(f, tw.pos) > 0.0 && plane_distance(f, p) > 0.0);
                let q_off = [
                    q[0] + FACE_PROBE_M * f.normal[0],
                    q[1] + FACE_PROBE_M * f.normal[1],
                    q[2] + FACE_PROBE_M * f.normal[2],
                ];
                assert!(!idx.segment_blocked(&m.buildings, tw.pos, q_off, &mut sc));
                assert!(!idx.segment_blocked(&m.buildings, q_off, p, &mut sc));
                let legs = norm(sub(q, tw.pos)) + norm(sub(p, q));
                assert!((legs - r.length_m).abs() < 1e-6, "{legs} vs {}", r.length_m);
                assert!(r.length_m >= norm(sub(p, tw.pos)) - 1e-9);
                assert!(r.gain.norm() < free_space(r.length_m) + 1e-18);
                assert!(r.gain.norm().is_finite() && r.gain != Complex64::new(0.0, 0.0));
                n_roof += (f.kind == FaceKind::Roof) as usize;
                n_refl += 1;
            }
        }
    }
    let per_call_us = t0.elapsed().as_secs_f64() * 1e6 / calls as f64;
    println!(
        "delft: {calls} traces ({} faces), {n_los} LOS, {n_refl} reflections ({n_roof} roof), \
         {n_blocked_with_refl} NLOS traces with a reflection, {per_call_us:.1} us per trace incl. checks",
        rt.scene().faces.len()
    );
    // The scene must exercise every branch: blocked and clear LOS, walls and roofs.
    assert!(
        n_los > calls / 4 && n_los < calls,
        "{n_los} of {calls} in LOS"
    );
    assert!(
        n_roof > 0 && n_refl > n_roof,
        "{n_refl} reflections, {n_roof} roof"
    );
    assert!(
        n_blocked_with_refl > 0,
        "no NLOS point reached by a reflection"
    );
}

fn opts_full(order: u8, diffraction: bool, pol: TxPolarisation) -> RayOptions {
    RayOptions {
        max_order: order,
        diffraction,
        polarimetry: Polarimetry::Field(pol),
        ..RayOptions::new(CARRIER_HZ)
    }
}

/// A street canyon: slabs x in [10, 12] and x in [-12, -10], long in y, 30 m high.
fn canyon() -> Map {
    map(vec![
        boxed([10.0, -80.0, 0.0], [12.0, 80.0, 30.0], Material::Concrete),
        boxed([-12.0, -80.0, 0.0], [-10.0, 80.0, 30.0], Material::Concrete),
    ])
}

#[test]
fn second_order_canyon_paths_are_double_images_with_specular_legs() {
    let m = canyon();
    let rt = tracer_of(&m, opts_full(2, false, TxPolarisation::Vertical));
    let faces = planner_faces(&m);
    let (tx, rx) = ([2.0, -30.0, 12.0], [-3.0, 25.0, 8.0]);
    let mut out = Vec::new();
    rt.trace(tx, rx, &mut out);
    let second: Vec<_> = out.iter().filter(|p| p.order == 2).collect();
    // East wall then west wall, and west then east: exactly two.
    assert_eq!(second.len(), 2, "{out:?}");
    for p in &second {
        let (f1, f2) = (&faces[p.ids[0] as usize], &faces[p.ids[1] as usize]);
        let i1 = planner::multipath::image(f1, tx).0;
        let i2 = planner::multipath::image(f2, i1).0;
        assert!((p.length_m - norm(sub(i2, rx))).abs() < 1e-9);
        let (q1, q2) = (p.points[0], p.points[1]);
        assert!(plane_distance(f1, q1).abs() < 1e-9 && plane_distance(f2, q2).abs() < 1e-9);
        let legs = norm(sub(q1, tx)) + norm(sub(q2, q1)) + norm(sub(rx, q2));
        assert!((legs - p.length_m).abs() < 1e-9);
        // Field mode, horizontal-ish legs, vertical field: both reflections close to TE.
        let g = p.gain.norm() / free_space(p.length_m);
        assert!(g > 0.0 && g < 1.0, "{g}");
    }
    // First order also present (one per wall) and sorted by length after the LOS.
    assert_eq!(out.iter().filter(|p| p.order == 1).count(), 2);
    assert_eq!(out[0].kind, PathKind::Los);
    assert!(out[1..].windows(2).all(|w| w[0].length_m <= w[1].length_m));
}

#[test]
fn second_order_path_dropped_when_its_middle_leg_is_blocked() {
    let mut m = canyon();
    let rt = tracer_of(&m, opts_full(2, false, TxPolarisation::Vertical));
    let (tx, rx) = ([2.0, -30.0, 12.0], [-3.0, 25.0, 8.0]);
    let mut clear = Vec::new();
    rt.trace(tx, rx, &mut clear);
    // The east-then-west path crosses the street between its two specular points; a kiosk there blocks it.
    let p = clear
        .iter()
        .find(|p| p.order == 2 && p.points[0][0] > 0.0)
        .copied()
        .unwrap();
    let mid = [
        0.5 * (p.points[0][0] + p.points[1][0]),
        0.5 * (p.points[0][1] + p.points[1][1]),
    ];
    m.buildings.push(boxed(
        [mid[0] - 0.5, mid[1] - 0.5, 0.0],
        [mid[0] + 0.5, mid[1] + 0.5, 29.0],
        Material::Metal,
    ));
    let rt = tracer_of(&m, opts_full(2, false, TxPolarisation::Vertical));
    let mut out = Vec::new();
    rt.trace(tx, rx, &mut out);
    assert!(
        !out.iter().any(|q| q.order == 2
            && q.points[0][0] > 0.0
            && q.points[1][0] < 0.0
            && (q.length_m - p.length_m).abs() < 1e-6),
        "{out:?}"
    );
    assert!(
        out.iter().any(|q| q.order == 2),
        "the other order-2 path stays"
    );
}

#[test]
fn ground_then_wall_is_a_combined_second_order_path_and_v_pol_ground_is_gamma_parallel() {
    let m = wall_map();
    let mut opts = opts_full(2, false, TxPolarisation::Vertical);
    let rt = tracer_with_ground(&m, opts, 15.0);
    let (tx, rx) = ([-60.0, 0.0, 25.0], [0.0, 5.0, 12.0]);
    let mut out = Vec::new();
    rt.trace(tx, rx, &mut out);
    let labels: Vec<&str> = out.iter().map(|p| p.label()).collect();
    assert!(
        labels.contains(&"ground") && labels.contains(&"reflection+ground"),
        "{labels:?}"
    );
    // Ground-then-wall and wall-then-ground share one image (perpendicular mirrors commute) and only one
    // of them has both points on their faces.
    let combo: Vec<_> = out
        .iter()
        .filter(|p| p.label() == "reflection+ground")
        .collect();
    assert_eq!(combo.len(), 1, "{labels:?}");
    assert!((combo[0].length_m - norm(sub([80.0, 0.0, -25.0], rx))).abs() < 1e-9);
    assert_eq!(combo[0].ids[0], GROUND_ID, "ground first here");
    // The ground path of a vertical transmitter to a vertical receiver is Gamma_parallel (P.2040 (31b)) times
    // free space: the plane of incidence contains both fields.
    let g = out.iter().find(|p| p.label() == "ground").unwrap();
    let a = (tx[2] + rx[2]) / g.length_m;
    let (_, tm) = channel::material::fresnel_te_tm(Complex64::new(15.0, 0.0), a);
    assert!(
        (g.gain - tm * free_space(g.length_m)).norm() < 1e-12 * free_space(g.length_m) + 1e-15,
        "{} {}",
        g.gain,
        tm
    );
    // The wall path of the same link is TE (vertical field, vertical wall, plane of incidence horizontal):
    // nearly so here, the rays are only 12 deg from horizontal.
    opts.max_order = 1;
    let w = tracer_of(&m, opts);
    w.trace([0.0, -20.0, 10.0], [2.0, 20.0, 10.0], &mut out);
    let r = reflections(&out)[0];
    let cos_i = (10.0 + 8.0) / r.length_m;
    let te = fresnel_coefficient(5.24, cos_i, Polarisation::Te);
    assert!(
        (r.gain - te * free_space(r.length_m)).norm() < 1e-12,
        "{} {}",
        r.gain,
        te
    );
    assert!(out.iter().all(|p| !p.elements().contains(&GROUND_ID)));
}

#[test]
fn field_mode_los_follows_the_transmit_polarisation() {
    let m = map(vec![]);
    let (tx, rx) = ([0.0, 0.0, 30.0], [80.0, 10.0, 20.0]);
    let mut out = Vec::new();
    let fs = free_space(norm(sub(rx, tx)));
    for (pol, want) in [
        (TxPolarisation::Vertical, 1.0),
        (TxPolarisation::Horizontal, 0.0),
        (TxPolarisation::Slant45, std::f64::consts::FRAC_1_SQRT_2),
    ] {
        tracer_of(&m, opts_full(1, false, pol)).trace(tx, rx, &mut out);
        assert_eq!(out.len(), 1);
        assert!(
            (out[0].gain.norm() - want * fs).abs() < 1e-15,
            "{pol:?} {}",
            out[0].gain
        );
    }
}

/// The total field sum of gain * exp(-jkL) at `rx`.
fn total_field(rt: &RayTracer, tx: [f64; 3], rx: [f64; 3]) -> Complex64 {
    let mut out = Vec::new();
    rt.trace(tx, rx, &mut out);
    let k = std::f64::consts::TAU * CARRIER_HZ / 299_792_458.0;
    out.iter()
        .map(|p| p.gain * Complex64::from_polar(1.0, -k * p.length_m))
        .sum()
}

#[test]
fn diffraction_keeps_the_total_field_continuous_across_shadow_and_reflection_boundaries() {
    // A building in the x < 0, y < 0 quadrant; the transmitter north of it; receivers east of it at x = 10
    // moving south across the reflection boundary of the north wall (y = +2) and the corner's shadow
    // boundary (y = -2).
    let m = map(vec![boxed(
        [-100.0, -100.0, 0.0],
        [0.0, 0.0, 50.0],
        Material::Brick,
    )]);
    let tx = [-50.0, 10.0, 10.0];
    for pol in [
        Polarimetry::Field(TxPolarisation::Vertical),
        Polarimetry::Scalar(Polarisation::Te),
        Polarimetry::Scalar(Polarisation::Tm),
    ] {
        let opts = RayOptions {
            max_order: 1,
            diffraction: true,
            polarimetry: pol,
            ..RayOptions::new(CARRIER_HZ)
        };
        let rt = tracer_of(&m, opts);
        for y in [2.0, -2.0] {
            let a = total_field(&rt, tx, [10.0, y + 1e-5, 10.0]);
            let b = total_field(&rt, tx, [10.0, y - 1e-5, 10.0]);
            let los = free_space(norm(sub([10.0, y, 10.0], tx)));
            assert!(
                (a - b).norm() < 0.02 * los,
                "{pol:?} y {y}: {a} vs {b} (LOS {los})"
            );
        }
        // The corner diffracts into the shadow: a path of order 1 whose point is on the edge x = y = 0.
        let mut out = Vec::new();
        rt.trace(tx, [10.0, -20.0, 10.0], &mut out);
        let d: Vec<_> = out
            .iter()
            .filter(|p| p.kind == PathKind::Diffraction)
            .collect();
        assert!(!d.is_empty(), "{out:?}");
        let q = d[0].points[0];
        assert!(
            q[0].abs() < 1e-9 && q[1].abs() < 1e-9 && (q[2] - 10.0).abs() < 1e-6,
            "{q:?}"
        );
        // Deep in the shadow, well below the LOS level, above nothing.
        let rel = d[0].gain.norm() / free_space(d[0].length_m);
        assert!(rel > 0.01 && rel < 0.5, "{rel}");
    }
    // The roof edge of a lower block: the field is in the plane of incidence (hard polarisation).
    let m2 = map(vec![boxed(
        [-100.0, -100.0, 0.0],
        [0.0, 100.0, 20.0],
        Material::Brick,
    )]);
    let tx2 = [-50.0, 0.0, 30.0];
    for pol in [
        Polarimetry::Field(TxPolarisation::Vertical),
        Polarimetry::Scalar(Polarisation::Tm),
        Polarimetry::Scalar(Polarisation::Average),
    ] {
        let opts = RayOptions {
            max_order: 1,
            diffraction: true,
            polarimetry: pol,
            ..RayOptions::new(CARRIER_HZ)
        };
        let rt = tracer_of(&m2, opts);
        // Shadow boundary of the roof edge at z = 18, the roof's reflection boundary at z = 22.
        for z in [18.0, 22.0] {
            let a = total_field(&rt, tx2, [10.0, 0.0, z + 1e-5]);
            let b = total_field(&rt, tx2, [10.0, 0.0, z - 1e-5]);
            let los = free_space(60.0);
            assert!(
                (a - b).norm() < 0.02 * los,
                "{pol:?} z {z}: {a} vs {b} (LOS {los})"
            );
        }
    }
    // Without diffraction the field jumps at the shadow boundary: the test above can fail.
    let rt = tracer_of(&m, opts_full(1, false, TxPolarisation::Vertical));
    let a = total_field(&rt, tx, [10.0, -2.0 + 1e-5, 10.0]);
    let b = total_field(&rt, tx, [10.0, -2.0 - 1e-5, 10.0]);
    assert!((a - b).norm() > 0.5 * free_space(60.0));
}

#[test]
fn receivers_inside_buildings_are_detected() {
    let m = canyon();
    let s = scene_from_map(&m, Permittivity::Real, None).unwrap();
    assert!(s.inside([11.0, 0.0, 10.0]));
    assert!(!s.inside([0.0, 0.0, 10.0]));
    assert!(!s.inside([11.0, 0.0, 31.0]));
    assert!(s.under_building([11.0, 5.0, 0.001]) && !s.under_building([0.0, 5.0, 0.001]));
    // Roof-wall edges and vertical corners of two boxes: 8 + 8 convex edges, none at the open bottom.
    assert_eq!(s.edges.len(), 16, "{:?}", s.edges.len());
    assert!(s.edges.iter().all(|e| (e.n - 1.5).abs() < 1e-9));
}

#[test]
fn terraced_buildings_have_no_wedge_along_their_party_wall() {
    let m = map(vec![
        boxed([0.0, 0.0, 0.0], [10.0, 10.0, 10.0], Material::Brick),
        boxed([10.0, 0.0, 0.0], [20.0, 10.0, 10.0], Material::Brick),
    ]);
    let s = scene_from_map(&m, Permittivity::Real, None).unwrap();
    // Each box alone has 4 roof edges and 4 vertical corners; the shared wall's top and its two vertical
    // ends are met by four faces (facades flush, roofs flush): no diffraction there.
    assert_eq!(s.edges.len(), 10, "{:?}", s.edges);
    assert!(s
        .edges
        .iter()
        .all(|e| (e.a[0] - 10.0).abs() > 1e-9 || (e.b[0] - 10.0).abs() > 1e-9));
}
