//! `cellnav gen-city`: writes a deterministic synthetic LoD2 city (CityJSON) and its towers (CSV) for
//! planning at scale, e.g. the 2 x 2 km, 10 000-building, 10-tower city of the planner's benchmark.

use anyhow::Context;
use std::fmt::Write as _;
use std::path::PathBuf;

/// Arguments of `cellnav gen-city`.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Example:\n  cellnav gen-city --size-km 2 --buildings 10000 --towers 10 --seed 17 --out city.city.json\n  \
    cellnav plan --map city.city.json --towers city.towers.csv --bounds=-1000,-1000,0,1000,1000,100 \\\n    \
    --start=-990,-990,90 --target=990,990,90 --lazy --out plan/"
)]
pub struct Args {
    /// Side of the square city, km (centred on the local origin).
    #[arg(long, default_value_t = 2.0)]
    size_km: f64,
    /// Number of buildings (one per plot of a square lattice).
    #[arg(long, default_value_t = 10_000)]
    buildings: usize,
    /// Number of towers (1-32), on masts at street crossings.
    #[arg(long, default_value_t = 10)]
    towers: usize,
    /// Seed: the same seed gives the same city.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Output CityJSON file.
    #[arg(long)]
    out: PathBuf,
    /// Output towers CSV (pci,x_m,y_m,z_m in the map's local frame); default: OUT with `.towers.csv` in
    /// place of `.city.json` / `.json`.
    #[arg(long)]
    towers_out: Option<PathBuf>,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let city = planner::city_gen::generate(&planner::city_gen::CityParams {
        size_m: a.size_km * 1000.0,
        buildings: a.buildings,
        towers: a.towers,
        seed: a.seed,
    })?;
    let (doc, centre) = planner::city_json_out::to_cityjson(&city.buildings);
    std::fs::write(&a.out, serde_json::to_string(&doc)?)
        .with_context(|| format!("writing {}", a.out.display()))?;
    let towers_out = a.towers_out.clone().unwrap_or_else(|| {
        let name = a
            .out
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let stem = name
            .strip_suffix(".city.json")
            .or_else(|| name.strip_suffix(".json"))
            .unwrap_or(&name);
        a.out.with_file_name(format!("{stem}.towers.csv"))
    });
    // The reader centres the map on its vertices' xy extent; the towers go in that same local frame.
    let mut csv = "pci,x_m,y_m,z_m\n".to_string();
    for t in &city.towers {
        let _ = writeln!(
            csv,
            "{},{:.3},{:.3},{:.3}",
            t.pci,
            t.pos[0] - centre[0],
            t.pos[1] - centre[1],
            t.pos[2]
        );
    }
    std::fs::write(&towers_out, csv)
        .with_context(|| format!("writing {}", towers_out.display()))?;
    tracing::info!(
        "{} buildings ({} sloped roofs), {} towers; local frame = generated - ({:.3}, {:.3}) m: {} and {}",
        city.buildings.len(),
        city.roofs
            .iter()
            .filter(|r| **r != planner::city_gen::Roof::Flat)
            .count(),
        city.towers.len(),
        centre[0],
        centre[1],
        a.out.display(),
        towers_out.display()
    );
    Ok(())
}
