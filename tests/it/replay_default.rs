//! The replay on the built-in default scenario (the paper's experiment): the planned route must avoid the
//! multipath the shortest route flies through, and the EKF's errors must show it; the signal level (I/Q
//! through the receiver) must agree with the measurement level; runs are deterministic per seed.
#![allow(clippy::unwrap_used)] // Tests may unwrap (project rules).

use cellnav::replay::report::{figures, reductions, FIRST_ORDER_CHANNEL};
use cellnav::replay::scenario::{parse, Scenario, DEFAULT_SCENARIO_TOML};
use cellnav::replay::{run, Options, Outcome, Route, RouteOutcome};
use std::path::Path;

fn route(o: &Outcome, r: Route) -> &RouteOutcome {
    o.routes.iter().find(|x| x.route == r).unwrap()
}

fn quiet(_: &str, _: usize, _: usize) {}

/// Under the richer channel (second order, the ground, diffraction) the planned route must still beat the
/// shortest by at least this much in 2-D RMSE, %: measured 18.1 / 17.5 / 17.9 % over seeds 1-20, 21-40,
/// 41-60 (2026-12-24); the floor is a third under the lowest, so a change that halves the benefit fails.
const RICH_MIN_RMSE_REDUCTION_PCT: f64 = 12.0;
/// The same for the maximum error, %: measured 24.5 / 24.9 / 30.4 %.
const RICH_MIN_MAX_REDUCTION_PCT: f64 = 16.0;

/// The default's targets (SPEC section 7's campus, the OCXO clock), over seeds 1-20, 21-40 and 41-60 at
/// measurement level (seconds; the headline signal level is the documented bench run in docs/replay.md,
/// "The demo's targets"). Issue 16's targets (planned route at most 1.5x the shortest, 2-D RMSE reduced
/// by at least 40% and maximum error by at least 60%; measured 60.2% / 65.8%, 62.2% / 66.3%,
/// 66.4% / 73.4%) were set in the first-order world and are pinned on the report's first-order-channel
/// row of the same flight. The world the replay flies now is the richer channel, where the hall's shadow
/// is partly lit by diffraction over the hall's roof and every pseudorange carries the ground's short echo:
/// there the planned route still wins (RICH_MIN_*), by far less (docs/replay_channel.md, "The demo under
/// the richer channel"). The planned route also meets some multipath off the library wall (docs/replay.md,
/// "Still open on campus_ocxo"), so what is pinned is that its multipath stays under the shortest route's.
#[test]
fn default_scenario_meets_its_targets_over_three_seed_batches() {
    for seed in [1u64, 21, 41] {
        let o = run(
            Scenario::builtin_default().unwrap(),
            &Options {
                monte_carlo: Some(20),
                signal: Some(0),
                seed: Some(seed),
                first_order_channel: true,
                ..Default::default()
            },
            &quiet,
        )
        .unwrap();
        let (sh, pl) = (route(&o, Route::Shortest), route(&o, Route::Planned));
        let ratio = pl.length_m / sh.length_m;
        assert!(
            ratio <= 1.5,
            "planned {:.1} m vs shortest {:.1} m",
            pl.length_m,
            sh.length_m
        );
        // The multipath the EKF sees (differential pseudorange errors against the physical channel).
        let b_max = o.scenario.file.planner.b_max_m;
        let worst = |r: &RouteOutcome| {
            r.measurement
                .iter()
                .map(|x| x.drho_error.max_abs_m)
                .fold(0.0, f64::max)
        };
        let rms = |r: &RouteOutcome| {
            r.measurement
                .iter()
                .map(|x| x.drho_error.rms_m)
                .sum::<f64>()
                / r.measurement.len() as f64
        };
        let (r_rmse, r_max) = reductions(&o, "measurement").unwrap();
        let fs = figures(&sh.measurement).unwrap();
        let fp = figures(&pl.measurement).unwrap();
        println!(
            "seeds {seed}-{}: drho rms {:.2} -> {:.2} m, max {:.2} -> {:.2} m; 2-D RMSE {:.2} +- {:.2} -> {:.2} +- {:.2} m \
             ({r_rmse:.2}%), max {:.2} -> {:.2} m ({r_max:.2}%), length ratio {ratio:.3}",
            seed + 19, rms(sh), rms(pl), worst(sh), worst(pl), fs.rmse_2d.mean, fs.rmse_2d.std,
            fp.rmse_2d.mean, fp.rmse_2d.std, fs.max_error_2d.mean, fp.max_error_2d.mean
        );
        assert!(
            worst(sh) > 2.0 * b_max,
            "the shortest route should meet harmful multipath"
        );
        assert!(worst(pl) < 0.5 * worst(sh));
        assert!(rms(pl) < rms(sh));
        assert!(
            r_rmse >= RICH_MIN_RMSE_REDUCTION_PCT,
            "seeds {seed}+: 2-D RMSE reduction {r_rmse:.2}%"
        );
        assert!(
            r_max >= RICH_MIN_MAX_REDUCTION_PCT,
            "seeds {seed}+: max error reduction {r_max:.2}%"
        );
        let (f_rmse, f_max) = reductions(&o, FIRST_ORDER_CHANNEL).unwrap();
        println!("seeds {seed}+, first-order channel: {f_rmse:.2}% / {f_max:.2}%");
        assert!(
            f_rmse >= 40.0,
            "seeds {seed}+, first-order channel: 2-D RMSE reduction {f_rmse:.2}%"
        );
        assert!(
            f_max >= 60.0,
            "seeds {seed}+, first-order channel: max error reduction {f_max:.2}%"
        );
    }
}

/// `scenarios/campus_table1_clock.toml`: the same flight under Table I's printed clock. Its planned route
/// gains little (measured 4.0% / 10.6%), and the default's report carries it as the row under Table II.
#[test]
fn table_i_clock_scenario_and_the_report_row_agree() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/campus_table1_clock.toml");
    let t1 = run(
        Scenario::load(&path).unwrap(),
        &Options {
            monte_carlo: Some(20),
            signal: Some(0),
            table_i_clock: true,
            ..Default::default()
        },
        &quiet,
    )
    .unwrap();
    // Its clock is Table I's: no second set of runs.
    assert!(t1.routes.iter().all(|r| r.table_i_clock.is_empty()));
    let (a_rmse, a_max) = reductions(&t1, "measurement").unwrap();
    let d = run(
        Scenario::builtin_default().unwrap(),
        &Options {
            monte_carlo: Some(20),
            signal: Some(0),
            table_i_clock: true,
            ..Default::default()
        },
        &quiet,
    )
    .unwrap();
    let (b_rmse, b_max) = reductions(&d, cellnav::replay::report::TABLE_I_CLOCK).unwrap();
    println!(
        "Table I clock: scenario {a_rmse:.2}% / {a_max:.2}%, report row {b_rmse:.2}% / {b_max:.2}%"
    );
    assert!((a_rmse - b_rmse).abs() < 1e-9 && (a_max - b_max).abs() < 1e-9);
    assert!(a_rmse < 15.0 && a_max < 30.0, "{a_rmse:.2}% / {a_max:.2}%");
    let md = cellnav::replay::report::report_md(&d);
    assert!(md.contains("| same flight, Table I's printed clock |"));
}

/// The report's first-order-channel row is the same routes and seeds flown through
/// `ChannelSpec::into_first_order()`: it must equal a replay of the default with that channel and the
/// default's window fixed (the planner plans on the map, whatever the world's physics).
/// `scenarios/default_first_order_channel.toml` is that channel with the synthetic window, as the replay flew
/// before issue 18.
#[test]
fn first_order_channel_row_is_the_same_flight_through_the_first_order_channel() {
    let opts = Options {
        monte_carlo: Some(5),
        signal: Some(0),
        first_order_channel: true,
        ..Default::default()
    };
    let d = run(Scenario::builtin_default().unwrap(), &opts, &quiet).unwrap();
    assert!(!d.scenario.file.channel.is_first_order());
    let mut f = parse(DEFAULT_SCENARIO_TOML, "default").unwrap();
    f.channel = f.channel.into_first_order();
    f.planner.thresholds = cellnav::replay::scenario::Thresholds::Fixed;
    f.planner.tau_min_m = d.thresholds.tau_min_m;
    f.planner.tau_max_m = d.thresholds.tau_max_m;
    let f1 = run(
        Scenario::from_file(f, Path::new(".")).unwrap(),
        &opts,
        &quiet,
    )
    .unwrap();
    assert!(f1.scenario.file.channel.is_first_order());
    // Its channel is the first-order one already: no second set of runs.
    assert!(f1.routes.iter().all(|r| r.first_order_channel.is_empty()));
    for (a, b) in f1.routes.iter().zip(&d.routes) {
        assert_eq!(a.waypoints, b.waypoints);
        for (x, y) in a.measurement.iter().zip(&b.first_order_channel) {
            assert_eq!(x.accuracy, y.accuracy);
            assert_eq!(x.drho_error, y.drho_error);
        }
        // The richer channel is another world: other errors.
        assert_ne!(
            b.measurement[0].drho_error,
            b.first_order_channel[0].drho_error
        );
    }
    let md = cellnav::replay::report::report_md(&d);
    assert!(md.contains("| same flight, the first-order channel"));
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/default_first_order_channel.toml");
    assert!(Scenario::load(&path).unwrap().file.channel.is_first_order());
}

#[test]
fn replay_is_deterministic_per_seed() {
    let opts = Options {
        monte_carlo: Some(3),
        signal: Some(0),
        ..Default::default()
    };
    let a = run(Scenario::builtin_default().unwrap(), &opts, &quiet).unwrap();
    let b = run(Scenario::builtin_default().unwrap(), &opts, &quiet).unwrap();
    for (ra, rb) in a.routes.iter().zip(&b.routes) {
        assert_eq!(ra.waypoints, rb.waypoints);
        for (x, y) in ra.measurement.iter().zip(&rb.measurement) {
            assert_eq!(x.seed, y.seed);
            assert_eq!(x.accuracy, y.accuracy);
        }
    }
    // Different seeds give different noise.
    let r = route(&a, Route::Shortest);
    assert_ne!(r.measurement[0].accuracy, r.measurement[1].accuracy);
}

/// A short flight at signal level: I/Q synthesised through the ray-traced channel, acquired and tracked
/// by the receiver; its differential pseudorange errors must match the measurement level's bias model.
#[test]
fn signal_level_short_flight_agrees_with_measurement_level() {
    let mut f = parse(DEFAULT_SCENARIO_TOML, "default").unwrap();
    // 6 s: along the library wall's multipath volume, west of the hall's shadow, ending south of it. A
    // replay must plan two different routes (identical ones are refused), and this test grades the
    // receiver, not the planner: Table I's fixed tau_max (25 m) gives a planned route that differs by a
    // few metres (1.009x) while the target stays feasible. The channel is the tracer's whatever the
    // planner's thresholds. (Before the default took the 45 m mast this flight ended at (-40, 12, 20)
    // with tau_max 12 m; with the mast that gives identical routes.)
    f.flight.start = [-115.0, 12.0, 20.0];
    f.flight.target = [-40.0, 0.0, 20.0];
    f.planner.thresholds = cellnav::replay::scenario::Thresholds::Fixed;
    f.planner.tau_max_m = 25.0;
    f.runs.seed = 7;
    let s = Scenario::from_file(f, Path::new(".")).unwrap();
    let o = run(
        s,
        &Options {
            monte_carlo: Some(1),
            signal: Some(1),
            ..Default::default()
        },
        &quiet,
    )
    .unwrap();
    for r in &o.routes {
        assert_eq!(r.acquired, vec![101], "{:?}: acquisition", r.route);
        let (sg, me) = (&r.signal[0].drho_error, &r.measurement[0].drho_error);
        println!(
            "{:?}: signal rms {:.2} max {:.2} mean {:.2} (n {}); measurement rms {:.2} max {:.2} mean {:.2} (n {})",
            r.route, sg.rms_m, sg.max_abs_m, sg.mean_m, sg.count, me.rms_m, me.max_abs_m, me.mean_m, me.count
        );
        assert!(
            sg.count as f64 >= 0.9 * me.count as f64,
            "signal level lost epochs"
        );
        // Stated bound: the two levels' RMS differential errors agree within 1 m, their extremes within 2.5 m
        // (the tracker averages a frame's channel, the bias model takes it at one instant).
        assert!(
            (sg.rms_m - me.rms_m).abs() <= 1.0,
            "rms {} vs {}",
            sg.rms_m,
            me.rms_m
        );
        assert!(
            (sg.max_abs_m - me.max_abs_m).abs() <= 2.5,
            "max {} vs {}",
            sg.max_abs_m,
            me.max_abs_m
        );
        let (a, b) = (
            r.signal[0].accuracy.rmse_2d_m,
            r.measurement[0].accuracy.rmse_2d_m,
        );
        assert!(a.is_finite() && b.is_finite());
    }
}

/// `scenarios/campus_ocxo.toml` (docs/replay.md, "The clock PSDs of Table I"): the default campus with an
/// OCXO-class clock, the hall's shadow lit by the library wall's reflection and GNSS 1 m. Through the
/// first-order channel (the world of the paper's comparison: no ground, no diffraction) the planned route
/// must beat the shortest by at least the paper's Table II reductions (30.69% RMSE, 58.86% max; measured
/// 60.2% / 65.8% over seeds 1-20, 62.2-66.4% / 66.3-73.4% over seeds 21-80 in batches of 20); through the
/// richer channel it does not (18.1% / 24.5%), which is said, not asserted. The same flight under Table I's
/// printed clock PSDs must gain little on either channel (measured 4.0% / 10.6% first-order, 1.8% / 2.6%
/// rich): that one tower's pseudorange goes into the clock state there, whatever its multipath, is what
/// this scenario rests on.
#[test]
fn campus_with_an_ocxo_clock_reaches_the_papers_reductions_and_table_i_clock_does_not() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/campus_ocxo.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let fly = |text: &str| {
        let f = parse(text, "campus_ocxo").unwrap();
        let o = run(
            Scenario::from_file(f, Path::new(".")).unwrap(),
            &Options {
                monte_carlo: Some(20),
                signal: Some(0),
                first_order_channel: true,
                ..Default::default()
            },
            &quiet,
        )
        .unwrap();
        let ratio = route(&o, Route::Planned).length_m / route(&o, Route::Shortest).length_m;
        (
            reductions(&o, "measurement").unwrap(),
            reductions(&o, FIRST_ORDER_CHANNEL).unwrap(),
            ratio,
        )
    };
    let ((q_rmse, q_max), (r_rmse, r_max), ratio) = fly(&text);
    println!(
        "OCXO clock: first-order channel 2-D RMSE -{r_rmse:.2}%, max -{r_max:.2}%; richer channel \
         -{q_rmse:.2}%, -{q_max:.2}%; length ratio {ratio:.3}"
    );
    assert!(ratio <= 1.5, "length ratio {ratio}");
    assert!(r_rmse >= 30.69, "2-D RMSE reduction {r_rmse:.2}%");
    assert!(r_max >= 58.86, "max error reduction {r_max:.2}%");

    let table_i = text
        .replace("s_wdt_s = 4e-20", "s_wdt_s = 4e-16")
        .replace("s_wdtdot_per_s = 7.89e-22", "s_wdtdot_per_s = 7.89e-18");
    assert!(table_i.contains("s_wdt_s = 4e-16") && table_i.contains("7.89e-18"));
    let ((u_rmse, u_max), (t_rmse, t_max), _) = fly(&table_i);
    println!(
        "Table I clock: first-order channel 2-D RMSE -{t_rmse:.2}%, max -{t_max:.2}%; richer channel \
         -{u_rmse:.2}%, -{u_max:.2}%"
    );
    for (a, b) in [(t_rmse, t_max), (u_rmse, u_max)] {
        assert!(
            a < 15.0 && b < 30.0,
            "Table I's clock let one tower move the position: {a:.2}% / {b:.2}%"
        );
    }
}
