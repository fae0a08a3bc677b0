//! A measurement-level flight (`navigator::sim`) and the navigator run over it, shared by the navigator
//! validation and reliability tests.
#![allow(clippy::unwrap_used)] // Tests may unwrap (project rules).

use navigator::model::{FilterConfig, State};
use navigator::navigate::{navigate, Inputs, NavRun, TowerPosition};
use navigator::sim::{simulate, SimConfig, SimEpoch};
use navigator::table::RowTable;
use navigator::track::TrackRow;

/// A simulated flight: its epochs, its towers and the configuration that made it.
pub struct Flight {
    pub epochs: Vec<SimEpoch>,
    pub towers: Vec<TowerPosition>,
    pub cfg: SimConfig,
}

/// Simulates `cfg`.
pub fn fly(cfg: SimConfig) -> Flight {
    let epochs = simulate(&cfg).unwrap();
    let towers = cfg
        .towers
        .iter()
        .map(|t| TowerPosition {
            pci: t.pci,
            pos_m: t.pos_m,
        })
        .collect();
    Flight {
        epochs,
        towers,
        cfg,
    }
}

/// The batch navigator over the flight, with the default filter (Table I).
pub fn run(f: &Flight, table: Option<&RowTable>, smooth: bool) -> NavRun {
    let gnss: Vec<_> = f.epochs.iter().filter_map(|e| e.gnss).collect();
    let uav: Vec<TrackRow> = f.epochs.iter().flat_map(|e| e.uav.clone()).collect();
    let base: Vec<TrackRow> = f.epochs.iter().flat_map(|e| e.base.clone()).collect();
    let model = FilterConfig::default().validate().unwrap();
    navigate(
        &Inputs {
            gnss: &gnss,
            uav: &uav,
            base: &base,
            towers: &f.towers,
            base_m: f.cfg.base_m,
            base_clock_m: f.cfg.base_clock_m,
            table,
        },
        &model,
        smooth,
    )
    .unwrap()
}

/// The true state at epoch time `t`.
pub fn truth_at(f: &Flight, t: f64) -> State {
    f.epochs
        .iter()
        .find(|e| (e.t_s - t).abs() < 1e-6)
        .map(|e| e.truth)
        .unwrap()
}
