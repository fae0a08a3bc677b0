//! The planner's table at its edges under position uncertainty, on a flight shaped like the one that
//! showed the failure: four towers; one tower +300 m off for 5 s; one tower NLOS with a +25 m bias for
//! 30 s, flagged by the table all along that stretch; 20 s without GNSS right after it.
//! Compared with a plain reference EKF that drops a tower when the row nearest its estimate flags it.
#![allow(clippy::unwrap_used)] // Tests may unwrap (project rules).

use navigator::accuracy::{accuracy, epoch_errors, Accuracy};
use navigator::ekf::{Ekf, TowerMeas};
use navigator::model::FilterConfig;
use navigator::navigate::{navigate, Inputs, NavEpoch, NavRun};
use navigator::sim::{BiasStep, SimConfig, SimTower, Trajectory};
use navigator::table::{Lookup, RowTable, TableRow};
use navigator::track::{wrap_range_m, TrackRow};

use crate::sim_flight::{fly, Flight};

/// The NLOS stretch, s from the start: the UAV flies x = 200 .. 350 m of its east leg at 5 m/s.
const NLOS_FROM_S: f64 = 40.0;
const NLOS_TO_S: f64 = 70.0;
const NLOS_BIAS_M: f64 = 25.0;
/// The GNSS outage, s from the start: right after the stretch, all four towers clean (an outage inside
/// the stretch leaves three towers for four unknowns, and every filter drifts off).
const OUTAGE: (f64, f64) = (70.0, 90.0);
/// The +300 m fault, s from the start.
const FAULT: (f64, f64) = (15.0, 20.0);
/// The planner's b_max the table's flags stand for, m (paper Table I).
const B_MAX_M: f64 = 4.0;

const FAULTY: u16 = 11;
const NLOS: u16 = 22;

/// The flight and its table (a 5 m grid over the flight's box; the NLOS tower flagged at every row of
/// x in [200, 350] m, where the UAV is during the stretch).
fn edge_flight(seed: u64, nlos_bias_m: f64) -> (Flight, RowTable) {
    let mut cfg = SimConfig::paper_default(seed);
    cfg.towers = [
        (FAULTY, [600.0, -400.0, 40.0]),
        (NLOS, [-300.0, 500.0, 35.0]),
        (33, [700.0, 600.0, 30.0]),
        (44, [-400.0, -500.0, 45.0]),
    ]
    .iter()
    .enumerate()
    .map(|(i, &(pci, pos_m))| SimTower {
        pci,
        pos_m,
        clock_offset_s: 1e-6 * (i as f64 + 1.0),
    })
    .collect();
    cfg.trajectory = Trajectory::Waypoints {
        points: vec![[0.0, 0.0, 30.0], [400.0, 0.0, 30.0], [400.0, 100.0, 30.0]],
        speed_mps: 5.0,
    };
    let t0 = cfg.t0_s;
    let step = |pci, from: f64, bias_m| BiasStep {
        pci,
        from_s: t0 + from,
        bias_m,
    };
    cfg.biases = vec![
        step(FAULTY, FAULT.0, 300.0),
        step(FAULTY, FAULT.1, -300.0),
        step(NLOS, NLOS_FROM_S, nlos_bias_m),
        step(NLOS, NLOS_TO_S, -nlos_bias_m),
    ];
    cfg.gnss_outages = vec![(t0 + OUTAGE.0, t0 + OUTAGE.1)];
    let f = fly(cfg);
    (f, stretch_table(&[FAULTY, NLOS, 33, 44]))
}

/// A 5 m grid over the flight's box, the NLOS tower flagged at every row of x in [200, 350] m.
fn stretch_table(pcis: &[u16]) -> RowTable {
    let mut rows = Vec::new();
    for i in -4..=84 {
        for j in -4..=24 {
            for k in 4..=8 {
                let p = [5.0 * i as f64, 5.0 * j as f64, 5.0 * k as f64];
                let flagged = if (200.0..=350.0).contains(&p[0]) {
                    vec![NLOS]
                } else {
                    vec![]
                };
                rows.push(TableRow { pos_m: p, flagged });
            }
        }
    }
    RowTable::new(rows, pcis.to_vec())
}

fn inputs<'a>(
    f: &'a Flight,
    gnss: &'a [navigator::ekf::GnssFix],
    uav: &'a [TrackRow],
    base: &'a [TrackRow],
    table: &'a RowTable,
) -> Inputs<'a> {
    Inputs {
        gnss,
        uav,
        base,
        towers: &f.towers,
        base_m: f.cfg.base_m,
        base_clock_m: f.cfg.base_clock_m,
        table: Some(table),
    }
}

fn truth(f: &Flight) -> Vec<(f64, [f64; 3])> {
    f.epochs
        .iter()
        .map(|e| (e.t_s, [e.truth[0], e.truth[1], e.truth[2]]))
        .collect()
}

/// Accuracy after the first second (the initialising fix's own error is not the filter's).
fn figures(f: &Flight, epochs: &[NavEpoch]) -> Accuracy {
    let after: Vec<NavEpoch> = epochs
        .iter()
        .filter(|e| e.t_s >= f.cfg.t0_s + 1.0)
        .cloned()
        .collect();
    accuracy(&epoch_errors(&after, &truth(f))).unwrap()
}

/// The navigator's run over the flight with `table`.
fn run_navigator(f: &Flight, table: &RowTable) -> NavRun {
    let gnss: Vec<_> = f.epochs.iter().filter_map(|e| e.gnss).collect();
    run_with(f, table, &gnss, &FilterConfig::default())
}

/// The filter's rule before the region rule became the default (2026-12-24): only the towers flagged
/// where the estimate most likely is are dropped, and one epoch's agreement within b_max re-admits one.
fn likely_position_rule() -> FilterConfig {
    FilterConfig {
        table_region_sigma: 0.0,
        ..FilterConfig::default()
    }
}

fn run_with(
    f: &Flight,
    table: &RowTable,
    gnss: &[navigator::ekf::GnssFix],
    cfg: &FilterConfig,
) -> NavRun {
    let uav: Vec<TrackRow> = f.epochs.iter().flat_map(|e| e.uav.clone()).collect();
    let base: Vec<TrackRow> = f.epochs.iter().flat_map(|e| e.base.clone()).collect();
    let model = cfg.validate().unwrap();
    navigate(&inputs(f, gnss, &uav, &base, table), &model, false).unwrap()
}

/// The reference: the same EKF, a tower dropped when the row nearest the estimate flags it.
fn run_reference(f: &Flight, table: &RowTable) -> Vec<NavEpoch> {
    let model = FilterConfig::default().validate().unwrap();
    let mut ekf = Ekf::new(model.clone());
    let mut out = Vec::new();
    for e in &f.epochs {
        ekf.predict_to(e.t_s).unwrap();
        let flagged: Vec<u16> = match table.lookup(ekf.position(), model.table_radius_m) {
            Lookup::On { flagged, .. } if ekf.is_initialised() => flagged.to_vec(),
            _ => Vec::new(),
        };
        let towers: Vec<TowerMeas> = e
            .uav
            .iter()
            .zip(&e.base)
            .filter(|(u, _)| !flagged.contains(&u.pci))
            .map(|(u, b)| {
                let t = f.towers.iter().find(|t| t.pci == u.pci).unwrap();
                let d = |a: [f64; 3]| {
                    ((a[0] - t.pos_m[0]).powi(2)
                        + (a[1] - t.pos_m[1]).powi(2)
                        + (a[2] - t.pos_m[2]).powi(2))
                    .sqrt()
                };
                TowerMeas {
                    pci: u.pci,
                    tower_m: t.pos_m,
                    base_range_m: d(f.cfg.base_m),
                    base_clock_m: f.cfg.base_clock_m,
                    drho_m: wrap_range_m(u.pseudorange_m - b.pseudorange_m),
                    receiver_var_m2: u.sigma_m.powi(2) + b.sigma_m.powi(2),
                }
            })
            .collect();
        let rep = ekf.update(e.gnss.as_ref(), &towers);
        if ekf.is_initialised() && !rep.initialised_position {
            out.push(NavEpoch {
                t_s: e.t_s,
                x: *ekf.state(),
                p: *ekf.covariance(),
                used: rep.used,
                excluded: (e.uav.len() - towers.len()) as u32,
                rejected: rep.rejected,
                gnss_used: rep.gnss_used,
                gnss_rejected: rep.gnss_rejected,
                off_table: false,
                reset: false,
            });
        }
    }
    out
}

/// How often the NLOS tower was applied during its biased stretch, and the largest 2-D error in the
/// stretch's last 5 s.
fn nlos_used_and_end_error(f: &Flight, run: &NavRun) -> (usize, f64) {
    let t0 = f.cfg.t0_s;
    let tr = truth(f);
    let mut end_err: f64 = 0.0;
    for e in &run.epochs {
        let t = e.t_s - t0;
        if (NLOS_TO_S - 5.0..NLOS_TO_S).contains(&t) {
            let p = navigator::io::interpolate(&tr, e.t_s).unwrap();
            end_err = end_err.max((e.x[0] - p[0]).hypot(e.x[1] - p[1]));
        }
    }
    // The table flags only the NLOS tower: an epoch of the stretch that excluded nothing and did not
    // reject it applied it.
    let used = run
        .epochs
        .iter()
        .filter(|e| (NLOS_FROM_S..NLOS_TO_S).contains(&(e.t_s - t0)))
        .filter(|e| e.excluded == 0)
        .filter(|e| {
            !run.rejections
                .iter()
                .any(|r| r.t_s == e.t_s && r.pci == Some(NLOS))
        })
        .count();
    (used, end_err)
}

#[test]
fn a_flagged_tower_stays_out_at_the_end_of_its_stretch_when_the_estimate_is_metres_off() {
    // What broke: about 2 s before the flagged stretch ended, with the estimate 6-7 m off the truth,
    // the flagged tower came back into the filter (used 4, excluded 0) and the error doubled. Here the
    // GNSS fixes of the stretch's last 10 s are 5 m ahead along the track, so the estimate leaves the
    // flagged rows before the UAV does; the tower's +8 m bias is inside the gates (the table alone can
    // stop it). The likely-position rule (k = 0) applies it at the end without b_max, and with b_max
    // also all along the stretch: one epoch's difference, 4.5 m of noise beside the 8 m bias, lands
    // within b_max one time in four. The default region rule keeps it out at the end, and its
    // averaged evidence keeps it out along the stretch.
    let (mut total, mut total_likely) = (0, 0);
    for with_b_max in [false, true] {
        for seed in [1, 2, 3] {
            let (f, table) = edge_flight(seed, 8.0);
            let table = if with_b_max {
                table.with_bias_bound(B_MAX_M)
            } else {
                table
            };
            let t_ahead = f.cfg.t0_s + NLOS_TO_S - 10.0;
            let gnss: Vec<_> = f
                .epochs
                .iter()
                .filter_map(|e| e.gnss)
                .map(|mut g| {
                    if (t_ahead..f.cfg.t0_s + NLOS_TO_S).contains(&g.t_s) {
                        g.pos_m[0] += 5.0;
                    }
                    g
                })
                .collect();
            let run = run_with(&f, &table, &gnss, &FilterConfig::default());
            let (used, end_err) = nlos_used_and_end_error(&f, &run);
            let likely = run_with(&f, &table, &gnss, &likely_position_rule());
            let (used_likely, _) = nlos_used_and_end_error(&f, &likely);
            eprintln!(
                "seed {seed}, b_max known {with_b_max}: the flagged tower applied in {used} epochs of its stretch \
                 (likely-position rule: {used_likely}), max 2-D error in its last 5 s {end_err:.2} m"
            );
            // One epoch at the very edge, where the estimate (biased by the fixes it trusts) is beyond
            // its own 3 sigma; with b_max, the first epochs after the bias appears, before the tower's
            // average has taken it in: at most 1% of the 300 epochs.
            let allowed = if with_b_max { 3 } else { 1 };
            assert!(
                used <= allowed,
                "seed {seed}: the flagged tower was applied in {used} epochs of its stretch"
            );
            total += used;
            total_likely += used_likely;
        }
    }
    assert!(
        10 * total < total_likely,
        "region rule {total} epochs, likely-position rule {total_likely}"
    );
}

/// The flight over five seeds: the navigator against the nearest-row reference, with the
/// pseudoranges as this receiver writes them and as another receiver does (`frame_start_sample` and
/// `doppler_hz` empty, no `sfn`, the rows of an epoch out of time order).
#[test]
fn the_flight_meets_its_targets_against_the_nearest_row_reference() {
    let (mut ours_max, mut ref_max, mut ours_rmse, mut ref_rmse) = (0.0f64, 0.0f64, 0.0, 0.0);
    let mut inside = Vec::new();
    let mut other_max = 0.0f64;
    let mut other_rmse = 0.0;
    let seeds = [1u64, 2, 3, 4, 5];
    for seed in seeds {
        let (f, table) = edge_flight(seed, NLOS_BIAS_M);
        let table = table.with_bias_bound(B_MAX_M);
        let run = run_navigator(&f, &table);
        let reference = run_reference(&f, &table);
        let (a, r) = (figures(&f, &run.epochs), figures(&f, &reference));
        let other = figures(&f, &run_other_receiver(&f, &table).epochs);
        eprintln!(
            "seed {seed}: navigator RMSE {:.2} max {:.2} in 3 sigma {:.3} | other receiver's CSV RMSE {:.2} max {:.2} in 3 sigma {:.3} | reference RMSE {:.2} max {:.2}",
            a.rmse_2d_m, a.max_error_2d_m, a.within_3sigma_fraction,
            other.rmse_2d_m, other.max_error_2d_m, other.within_3sigma_fraction,
            r.rmse_2d_m, r.max_error_2d_m
        );
        ours_max = ours_max.max(a.max_error_2d_m);
        ref_max = ref_max.max(r.max_error_2d_m);
        other_max = other_max.max(other.max_error_2d_m);
        ours_rmse += a.rmse_2d_m.powi(2) / seeds.len() as f64;
        ref_rmse += r.rmse_2d_m.powi(2) / seeds.len() as f64;
        other_rmse += other.rmse_2d_m.powi(2) / seeds.len() as f64;
        inside.push(a.within_3sigma_fraction);
        inside.push(other.within_3sigma_fraction);
    }
    let (ours_rmse, ref_rmse, other_rmse) = (ours_rmse.sqrt(), ref_rmse.sqrt(), other_rmse.sqrt());
    eprintln!(
        "all seeds: max {ours_max:.2} (other CSV {other_max:.2}) vs reference {ref_max:.2}; RMSE {ours_rmse:.2} (other CSV {other_rmse:.2}) vs {ref_rmse:.2}; in 3 sigma {inside:.3?}"
    );
    for (what, max, rmse) in [
        ("own", ours_max, ours_rmse),
        ("other", other_max, other_rmse),
    ] {
        assert!(
            max <= 1.5 * ref_max,
            "{what}: max {max} vs reference {ref_max}"
        );
        assert!(
            rmse <= 1.15 * ref_rmse,
            "{what}: RMSE {rmse} vs reference {ref_rmse}"
        );
    }
    assert!(inside.iter().all(|f| *f >= 0.95), "{inside:?}");
}

/// The flight's pseudoranges written as another receiver writes them, read back through the reader.
fn run_other_receiver(f: &Flight, table: &RowTable) -> NavRun {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, rows: Vec<&TrackRow>| {
        let mut s =
            String::from("pci,t_s,pseudorange_m,frame_start_sample,doppler_hz,sigma_m,snr_db\n");
        // Cells in reverse order within an epoch, each a microsecond later than the one before.
        for epoch in rows.chunks(f.towers.len()) {
            for (i, r) in epoch.iter().enumerate().rev() {
                s.push_str(&format!(
                    "{},{:.9},{:.4},,,{:.4},30\n",
                    r.pci,
                    r.t_s + 1e-6 * i as f64,
                    r.pseudorange_m,
                    r.sigma_m
                ));
            }
        }
        let p = dir.path().join(name);
        std::fs::write(&p, s).unwrap();
        navigator::io::read_track(&p).unwrap()
    };
    let uav = write("uav.csv", f.epochs.iter().flat_map(|e| &e.uav).collect());
    let base = write("base.csv", f.epochs.iter().flat_map(|e| &e.base).collect());
    let gnss: Vec<_> = f.epochs.iter().filter_map(|e| e.gnss).collect();
    let model = FilterConfig::default().validate().unwrap();
    let run = navigate(&inputs(f, &gnss, &uav, &base, table), &model, false).unwrap();
    assert_eq!(
        run.counters.pairing.paired,
        uav.len(),
        "{:?}",
        run.counters.pairing
    );
    run
}
