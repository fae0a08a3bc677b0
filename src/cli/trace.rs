//! `cellnav trace`: the replay's ray tracer as a command, in the frames of `plan`: one transmitter, a
//! file of receivers, every path with its length, gain and phase.

use super::numbers::floats;
use anyhow::Context;
use cellnav::replay::world::scene_from_map;
use cellnav::trace::{parse_receivers, path_row, trace_all, RxOutcome, PATHS_HEADER};
use channel::{
    DiffractionCoefficients, Face, ItuMaterial, Polarimetry, RayOptions, RayTracer, Scene,
    SceneMaterial, TxPolarisation, DEFAULT_GROUND_MATERIAL, MAX_ORDER,
};
use planner::map::Map;
use std::path::PathBuf;
use std::sync::Arc;

/// Arguments of `cellnav trace`.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Example:\n  cellnav trace --map campus.geojson --tx 0,-180,30 --rx rx.csv --max-order 2 \\\n    --diffraction --ground --out paths.csv\n\nPATHS.csv: rx,kind,order,length_m,gain_db,phase_rad; kind is los, reflection, ground,\nreflection+ground or diffraction; gain_db includes free-space loss and every coefficient (isotropic\nantennas, vertical receiver); phase_rad is that of gain * exp(-j 2 pi L / lambda)."
)]
pub struct Args {
    /// Building map: GeoJSON, CityJSON 1.1/2.0, or a box list ({"boxes": [...]}).
    #[arg(long)]
    map: PathBuf,
    /// ENU origin lat,lon,alt for WGS-84 maps (default: the map's centroid at height 0), as `plan`.
    #[arg(long, allow_hyphen_values = true)]
    origin: Option<String>,
    /// ITU-R P.2040 material of every building (default: each building's own), e.g. concrete, brick,
    /// glass, wood, metal, plasterboard.
    #[arg(long)]
    material: Option<String>,
    /// Transmitter x,y,z in the map's local frame, metres.
    #[arg(long, allow_hyphen_values = true)]
    tx: String,
    /// Receivers CSV: x_m,y_m,z_m.
    #[arg(long)]
    rx: PathBuf,
    /// Highest reflection order (ground reflections count), 0..=3.
    #[arg(long, default_value_t = 2)]
    max_order: u8,
    /// First-order UTD diffraction on the buildings' convex edges.
    #[arg(long)]
    diffraction: bool,
    /// The lossy-wedge diffraction coefficient: luebbers (Luebbers 1984, what the replay flies) or
    /// sionna-rt (Sionna RT's variant, for comparing with it path by path).
    #[arg(long, value_enum, default_value = "luebbers", requires = "diffraction")]
    diffraction_coefficients: CoefArg,
    /// Reflect off a flat ground (none under buildings) at --ground-z.
    #[arg(long)]
    ground: bool,
    /// The ground's ITU-R P.2040 material.
    #[arg(long, default_value = DEFAULT_GROUND_MATERIAL, requires = "ground")]
    ground_material: String,
    /// Height of the ground plane (default: the lowest building base of the map).
    #[arg(long, allow_hyphen_values = true, requires = "ground")]
    ground_z: Option<f64>,
    /// Transmit polarisation (the receiver is vertical).
    #[arg(long, value_enum, default_value = "v")]
    tx_polarization: PolArg,
    /// Carrier frequency, Hz (the paper's 1955 MHz by default).
    #[arg(long, default_value_t = 1.955e9)]
    carrier_hz: f64,
    /// Also write the scene traced (faces with rings, normal, material; materials' permittivities; the
    /// ground) as JSON, for an independent tracer (bench/compare_sionna.py).
    #[arg(long)]
    scene_json: Option<PathBuf>,
    /// Output paths CSV.
    #[arg(long)]
    out: PathBuf,
}

/// The scene as JSON: {"materials": [{"name", "eps_re", "eps_im"}], "faces": [{"rings", "normal",
/// "material", "building"}], "ground": {"z_m", "material"} | null}.
fn scene_json(s: &Scene) -> serde_json::Value {
    let materials: Vec<_> = s
        .materials
        .iter()
        .map(|m| serde_json::json!({"name": m.name, "eps_re": m.permittivity.re, "eps_im": m.permittivity.im}))
        .collect();
    let faces: Vec<_> = s
        .faces
        .iter()
        .map(|f| serde_json::json!({"rings": f.rings, "normal": f.normal, "material": f.material, "building": f.building}))
        .collect();
    let ground = s
        .ground
        .map(|g| serde_json::json!({"z_m": g.z_m, "material": g.material}));
    serde_json::json!({"materials": materials, "faces": faces, "ground": ground, "edges": s.edges.len()})
}

#[derive(clap::ValueEnum, Clone, Copy, Debug)]
enum CoefArg {
    Luebbers,
    SionnaRt,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug)]
enum PolArg {
    V,
    H,
    Slant45,
}

/// The scene of `map` with ITU materials at the carrier (every building `material` if given).
pub fn scene(
    map: &Map,
    carrier_hz: f64,
    material: Option<&str>,
    ground: Option<(f64, &str)>,
) -> anyhow::Result<Scene> {
    let g = match ground {
        Some((z, name)) => {
            let m = ItuMaterial::by_name(name).context("--ground-material")?;
            Some((
                z,
                SceneMaterial {
                    name: m.name.to_string(),
                    permittivity: m.permittivity(carrier_hz),
                },
            ))
        }
        None => None,
    };
    let base = scene_from_map(
        map,
        cellnav::replay::world::Permittivity::Itu { carrier_hz },
        g,
    )?;
    let Some(name) = material else {
        return Ok(base);
    };
    let m = ItuMaterial::by_name(name).context("--material")?;
    let mut materials = base.materials.clone();
    let idx = materials.len() as u32;
    materials.push(SceneMaterial {
        name: m.name.to_string(),
        permittivity: m.permittivity(carrier_hz),
    });
    let faces: Vec<Face> = base
        .faces
        .iter()
        .map(|f| Face {
            material: idx,
            ..f.clone()
        })
        .collect();
    Ok(Scene::new(faces, materials, base.ground)?)
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let origin = super::numbers::origin(a.origin.as_deref())?;
    if a.max_order as usize > MAX_ORDER {
        anyhow::bail!(
            "--max-order {}: above the maximum {MAX_ORDER} (the image tree grows as faces^order)",
            a.max_order
        );
    }
    let tx = floats::<3>(&a.tx, "--tx")?;
    let text =
        std::fs::read_to_string(&a.rx).with_context(|| format!("reading {}", a.rx.display()))?;
    let rxs = parse_receivers(&text, &a.rx.display().to_string())?;
    let map = Map::load(&a.map, origin)?;
    let ground = a.ground.then(|| {
        (
            a.ground_z.unwrap_or_else(|| map.extent()[2]),
            a.ground_material.as_str(),
        )
    });
    let scene = scene(&map, a.carrier_hz, a.material.as_deref(), ground)?;
    let opts = RayOptions {
        max_order: a.max_order,
        diffraction: a.diffraction,
        diffraction_coefficients: match a.diffraction_coefficients {
            CoefArg::Luebbers => DiffractionCoefficients::Luebbers,
            CoefArg::SionnaRt => DiffractionCoefficients::SionnaRt,
        },
        polarimetry: Polarimetry::Field(match a.tx_polarization {
            PolArg::V => TxPolarisation::Vertical,
            PolArg::H => TxPolarisation::Horizontal,
            PolArg::Slant45 => TxPolarisation::Slant45,
        }),
        ..RayOptions::new(a.carrier_hz)
    };
    if let Some(p) = &a.scene_json {
        std::fs::write(p, scene_json(&scene).to_string())
            .with_context(|| format!("writing {}", p.display()))?;
    }
    let tracer = RayTracer::try_new(Arc::new(scene), opts)?;
    let started = std::time::Instant::now();
    let outcomes = trace_all(&tracer, tx, &rxs)?;
    let mut s = format!("{PATHS_HEADER}\n");
    let (mut n_paths, mut inside) = (0usize, 0usize);
    for (i, o) in outcomes.iter().enumerate() {
        match o {
            RxOutcome::Inside => {
                inside += 1;
                eprintln!(
                    "note: {} row {i} {:?}: inside a building, no paths",
                    a.rx.display(),
                    rxs[i]
                );
            }
            RxOutcome::Paths(ps) => {
                for p in ps {
                    path_row(&mut s, i, p, a.carrier_hz);
                }
                n_paths += ps.len();
            }
        }
    }
    std::fs::write(&a.out, s).with_context(|| format!("writing {}", a.out.display()))?;
    println!(
        "trace: {} faces, {} edges, {} receivers ({inside} inside buildings), {n_paths} paths in {:.3} s -> {}",
        tracer.scene().faces.len(),
        tracer.scene().edges.len(),
        rxs.len(),
        started.elapsed().as_secs_f64(),
        a.out.display()
    );
    Ok(())
}
