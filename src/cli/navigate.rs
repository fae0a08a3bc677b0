//! `cellnav navigate`: the EKF over GNSS fixes and base-differenced pseudoranges from files; writes the
//! navigation CSV, `NAV.summary.json`, and optionally NMEA, a GIS track, a truth comparison and its plot.

use anyhow::Context;
use geodesy::EnuFrame;
use navigator::accuracy::{accuracy, epoch_errors, Accuracy};
use navigator::model::{FilterConfig, NoiseSource, OffTablePolicy};
use navigator::navigate::{navigate, Inputs, NavEpoch};
use navigator::{export, io, plot, smoother};
use std::path::{Path, PathBuf};

/// Most rejections listed one by one in the summary (all are counted).
const SUMMARY_MAX_REJECTIONS: usize = 10_000;

/// Arguments of `cellnav navigate`.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Example:\n  cellnav navigate --gnss gnss.csv --uav uav_pr.csv --base base_pr.csv \\\n    --base-position 12.5,-40,8 --towers towers.csv --table plan/table.csv --out nav.csv \\\n    --truth truth.csv --origin 33.9737,-117.3281,300 --track nav.geojson --nmea nav.nmea\n\n--uav and --base each take a pseudorange CSV (from `cellnav track`) or a capture (SigMF or WAV),\nwhich is then run through the receiver (acquire -> track) first."
)]
pub struct Args {
    /// GNSS fixes: CSV t_s,x_m,y_m,z_m,sigma_h_m,sigma_v_m (or lat_deg,lon_deg,alt_m), or NMEA GGA.
    #[arg(long)]
    gnss: PathBuf,
    /// UAV pseudoranges: a `track` CSV, or a capture (SigMF/WAV) run through the receiver.
    #[arg(long)]
    uav: PathBuf,
    /// Base pseudoranges: a `track` CSV, or a capture (SigMF/WAV) run through the receiver.
    #[arg(long)]
    base: PathBuf,
    /// Surveyed base position x,y,z in the local ENU frame, metres.
    #[arg(long, allow_hyphen_values = true)]
    base_position: String,
    /// The base's clock offset c*dt_base, metres (0: GPS-disciplined).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    base_clock_m: f64,
    /// Towers CSV: pci,x_m,y_m,z_m or pci,lat_deg,lon_deg,alt_m.
    #[arg(long)]
    towers: PathBuf,
    /// The planner's table CSV (i,x_m,y_m,z_m,nlos_<pci>...,multipath_<pci>...).
    #[arg(long)]
    table: Option<PathBuf>,
    /// Distance to the nearest table row beyond which the position is off the table, metres.
    #[arg(long, allow_hyphen_values = true)]
    table_radius: Option<f64>,
    /// Off the table, where no row lies within a few sigma either: use all towers (gated) or none.
    #[arg(long, value_enum)]
    off_table: Option<OffTableArg>,
    /// Where a tower measurement's variance comes from: the paper's fixed 2 sigma_cell^2, the receivers'
    /// sigma_m of UAV and base, or the larger of the two (default).
    #[arg(long, value_enum)]
    r_source: Option<RSourceArg>,
    /// Filter configuration JSON (navigator::model::FilterConfig; unknown fields are errors).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Navigation CSV to write ('-' for stdout); the summary goes to NAV.summary.json beside it.
    #[arg(long)]
    out: PathBuf,
    /// Truth CSV t_s,x_m,y_m,z_m for RMSE, max error, +-3 sigma coverage and the error plot.
    #[arg(long)]
    truth: Option<PathBuf>,
    /// Error plot (SVG) path; default NAV.errors.svg when --truth is given.
    #[arg(long)]
    plot: Option<PathBuf>,
    /// Also run the RTS smoother and write NAV.smoothed.csv.
    #[arg(long)]
    smooth: bool,
    /// ENU origin lat,lon,alt (degrees, metres) for lon/lat inputs and outputs.
    #[arg(long, allow_hyphen_values = true)]
    origin: Option<String>,
    /// NMEA GGA+RMC output file (needs --origin).
    #[arg(long)]
    nmea: Option<PathBuf>,
    /// GIS track output: .gpx, .kml or .geojson (needs --origin).
    #[arg(long)]
    track: Option<PathBuf>,
    /// The UTC date of NMEA GGA input fixes, YYYY-MM-DD: only needed when no RMC in the file gives it.
    #[arg(long)]
    nmea_date: Option<String>,
    /// The frame's origin from a summary.json (`plan`'s): instead of --origin.
    #[arg(long)]
    frame: Option<PathBuf>,
    /// Epochs per second in the NMEA, GPX, KML and GeoJSON outputs (the CSV keeps every epoch).
    #[arg(long, default_value_t = 5.0)]
    rate: f64,
    #[command(flatten)]
    mav: super::flight_args::MavlinkArgs,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug)]
enum RSourceArg {
    Fixed,
    Receiver,
    Larger,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug)]
enum OffTableArg {
    UseAll,
    ExcludeAll,
}

pub fn day_from_date(s: &str) -> anyhow::Result<i64> {
    let bad = || anyhow::anyhow!("--nmea-date {s:?}: expected YYYY-MM-DD");
    let p: Vec<&str> = s.split('-').collect();
    if p.len() != 3 {
        return Err(bad());
    }
    let (y, m, d): (i64, i64, i64) = (
        p[0].parse().map_err(|_| bad())?,
        p[1].parse().map_err(|_| bad())?,
        p[2].parse().map_err(|_| bad())?,
    );
    if !(1..=12).contains(&m) || !(1..=31).contains(&d) {
        return Err(bad());
    }
    // Days from civil (H. Hinnant's algorithm), then seconds.
    let y2 = if m <= 2 { y - 1 } else { y };
    let era = y2.div_euclid(400);
    let yoe = y2 - era * 400;
    let mp = (m + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    Ok((era * 146_097 + doe - 719_468) * 86_400)
}

fn sibling(out: &Path, suffix: &str) -> PathBuf {
    let stem = out
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    out.with_file_name(format!("{stem}.{suffix}"))
}

fn write(path: &Path, text: &str) -> anyhow::Result<()> {
    if path.as_os_str() == "-" {
        print!("{text}");
        return Ok(());
    }
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let origin_frame = super::numbers::origin(a.origin.as_deref())?.map(EnuFrame::new);
    let frame = super::flight_args::frame(origin_frame, a.frame.as_deref())?;
    if (a.nmea.is_some() || a.track.is_some()) && frame.is_none() {
        anyhow::bail!("--nmea and --track write lon/lat: they need --origin lat,lon,alt or --frame summary.json");
    }
    if !(a.rate.is_finite() && a.rate > 0.0) {
        anyhow::bail!("--rate {}: must be > 0 Hz", a.rate);
    }
    let mav_key = a.mav.signing.key()?;
    if mav_key.is_some() && a.mav.mavlink.is_none() {
        anyhow::bail!("--mavlink-key-file signs the MAVLink output: give --mavlink too");
    }
    let mav = a.mav.config(frame.as_ref(), false, mav_key.as_ref())?;
    // Opened before any work: a port that cannot be opened is one error, at once.
    let mav_report = std::sync::Arc::new(std::sync::Mutex::new(Default::default()));
    let mav_sink = mav
        .as_ref()
        .map(|c| {
            cellnav::pipeline::mavlink_out::MavlinkSink::new(
                Box::new(cellnav::pipeline::mavlink_out::NullSink),
                c,
                mav_report.clone(),
            )
        })
        .transpose()?;
    let base_m = super::numbers::floats::<3>(&a.base_position, "--base-position")?;
    if !a.base_clock_m.is_finite() {
        anyhow::bail!("--base-clock-m {}: must be finite", a.base_clock_m);
    }
    let cfg = filter_config(&a)?;
    let model = cfg.validate()?;
    let day = a.nmea_date.as_deref().map(day_from_date).transpose()?;

    let (gnss_file, satellites) = read_gnss(&a, frame.as_ref(), day)?;
    let gnss = &gnss_file.fixes;
    let uav = read_pseudoranges(&a.uav)?;
    let base = read_pseudoranges(&a.base)?;
    let towers = io::read_towers(&a.towers, frame.as_ref())?;
    let table = a.table.as_deref().map(io::read_table).transpose()?;
    let truth = a
        .truth
        .as_deref()
        .map(|p| io::read_truth(p, frame.as_ref()))
        .transpose()?;
    if gnss.is_empty() {
        anyhow::bail!(
            "{}: no GNSS fix: the filter initialises from the first one",
            a.gnss.display()
        );
    }

    let run = navigate(
        &Inputs {
            gnss,
            uav: &uav,
            base: &base,
            towers: &towers,
            base_m,
            base_clock_m: a.base_clock_m,
            table: table.as_ref(),
        },
        &model,
        a.smooth,
    )?;
    log_counters(&run, &a.towers);
    let c = &run.counters;
    write(&a.out, &export::nav_csv(&run.epochs))?;

    let smoothed = a.smooth.then(|| smoothed(&run)).flatten();
    if let (Some(s), false) = (&smoothed, a.out.as_os_str() == "-") {
        write(&sibling(&a.out, "smoothed.csv"), &export::nav_csv(s))?;
    }
    let kept: Vec<NavEpoch> =
        cellnav::flight::rate::decimate(run.epochs.iter().map(|e| e.t_s), a.rate)
            .into_iter()
            .map(|i| run.epochs[i].clone())
            .collect();
    write_exports(&a, &kept, frame.as_ref(), &satellites)?;
    let mavlink = match (mav_sink, &mav) {
        (Some(sink), Some(cfg)) => Some(send_mavlink(
            sink,
            &mav_report,
            cfg,
            &run.epochs,
            &satellites,
        )?),
        _ => None,
    };
    let (acc, acc_smoothed) = match &truth {
        Some(tr) => accuracy_and_plot(&a, &run.epochs, smoothed.as_deref(), tr)?,
        None => (None, None),
    };
    let summary = serde_json::json!({
        "epochs": run.epochs.len(),
        "gnss_fixes": gnss.len(),
        "uav_rows": uav.len(),
        "base_rows": base.len(),
        "towers": towers.len(),
        "table_rows": table.as_ref().map(|t| t.rows().len()),
        "counters": c,
        "rejections": run.rejections.iter().take(SUMMARY_MAX_REJECTIONS).collect::<Vec<_>>(),
        "accuracy": acc,
        "accuracy_smoothed": acc_smoothed,
        "config": cfg,
        "origin": super::flight_args::origin_json(frame.as_ref()),
        "nmea_input": gnss_file.nmea,
        "mavlink": mavlink,
    });
    if a.out.as_os_str() == "-" {
        eprintln!("{summary}");
    } else {
        write(
            &sibling(&a.out, "summary.json"),
            &serde_json::to_string_pretty(&summary)?,
        )?;
    }
    Ok(())
}

/// The GNSS fixes of `--gnss` (a bad NMEA sentence is counted and skipped, with one warning) and the
/// satellites in use at each fix that gives them.
fn read_gnss(
    a: &Args,
    frame: Option<&EnuFrame>,
    day: Option<i64>,
) -> anyhow::Result<(io::GnssFile, Vec<(f64, u8)>)> {
    let gnss_file = io::read_gnss_meta(&a.gnss, frame, day)?;
    if let Some(c) = &gnss_file.nmea {
        if c.bad_checksum + c.malformed > 0 {
            tracing::warn!(
                "{}: {} NMEA sentences with a bad checksum and {} malformed, skipped",
                a.gnss.display(),
                c.bad_checksum,
                c.malformed
            );
        }
    }
    let satellites: Vec<(f64, u8)> = gnss_file
        .fixes
        .iter()
        .zip(&gnss_file.satellites)
        .filter_map(|(f, s)| s.map(|n| (f.t_s, n)))
        .collect();
    Ok((gnss_file, satellites))
}

/// The run's epochs with the RTS smoother's states (None when the run cannot be smoothed).
fn smoothed(run: &navigator::navigate::NavRun) -> Option<Vec<NavEpoch>> {
    smoother::rts(run).map(|s| {
        run.epochs
            .iter()
            .zip(s)
            .map(|(e, (x, p))| NavEpoch { x, p, ..e.clone() })
            .collect()
    })
}

/// The filter's configuration: `--config`, else the default, with the flags' overrides.
fn filter_config(a: &Args) -> anyhow::Result<FilterConfig> {
    let mut cfg = match &a.config {
        Some(p) => {
            let text = io::read_text(p)?;
            serde_json::from_str::<FilterConfig>(&text)
                .with_context(|| format!("{}: not a valid filter configuration", p.display()))?
        }
        None => FilterConfig::default(),
    };
    if let Some(r) = a.table_radius {
        cfg.table_radius_m = r;
    }
    if let Some(o) = a.off_table {
        cfg.off_table = match o {
            OffTableArg::UseAll => OffTablePolicy::UseAll,
            OffTableArg::ExcludeAll => OffTablePolicy::ExcludeAll,
        };
    }
    if let Some(r) = a.r_source {
        cfg.r_source = match r {
            RSourceArg::Fixed => NoiseSource::Fixed,
            RSourceArg::Receiver => NoiseSource::Receiver,
            RSourceArg::Larger => NoiseSource::Larger,
        };
    }
    Ok(cfg)
}

/// The run's counts in the log: skipped towers and rows at warn, each gate rejection at debug, the
/// totals at info.
fn log_counters(run: &navigator::navigate::NavRun, towers_path: &std::path::Path) {
    for pci in &run.counters.unknown_towers {
        tracing::warn!(
            "PCI {pci} is in the pseudoranges but not in {}: skipped",
            towers_path.display()
        );
    }
    let c = &run.counters;
    let p = &c.pairing;
    if p.stale_base + p.missing_base + p.duplicate_base + p.duplicate_uav > 0 {
        tracing::warn!(
            "pairing: {} paired, {} without base, {} stale base, {} duplicated base, {} duplicated UAV rows skipped",
            p.paired, p.missing_base, p.stale_base, p.duplicate_base, p.duplicate_uav
        );
    }
    for r in &run.rejections {
        match r.pci {
            Some(pci) => tracing::debug!("t {:.3}: PCI {pci} rejected by the gate", r.t_s),
            None => tracing::debug!("t {:.3}: GNSS fix rejected by the gate", r.t_s),
        }
    }
    tracing::info!(
        "gates rejected {} tower measurements of {} and {} GNSS fixes of {} (each at debug level, --log debug); \
         the table dropped {} ({} of them at its edge; re-admitted {}); {} epochs off the table, {} towers dropped there",
        c.tower_rejected,
        c.tower_used + c.tower_rejected,
        c.gnss_rejected,
        c.gnss_used + c.gnss_rejected,
        c.tower_excluded,
        c.tower_excluded_edge,
        c.tower_reinstated,
        c.off_table_epochs,
        c.off_table_excluded
    );
}

/// `--nmea` and `--track` (GPX, KML or GeoJSON by extension) of the decimated epochs.
fn write_exports(
    a: &Args,
    kept: &[NavEpoch],
    frame: Option<&EnuFrame>,
    satellites: &[(f64, u8)],
) -> anyhow::Result<()> {
    if let (Some(path), Some(f)) = (&a.nmea, frame) {
        write(path, &export::nmea(kept, f, satellites))?;
    }
    if let (Some(path), Some(f)) = (&a.track, frame) {
        let ext = path
            .extension()
            .map(|e| e.to_string_lossy().to_lowercase())
            .unwrap_or_default();
        let text = match ext.as_str() {
            "gpx" => export::gpx(kept, f),
            "kml" => export::kml(kept, f),
            "geojson" | "json" => export::geojson(kept, f),
            _ => anyhow::bail!(
                "--track {}: extension must be .gpx, .kml or .geojson",
                path.display()
            ),
        };
        write(path, &text)?;
    }
    Ok(())
}

/// The accuracy against the truth of the epochs and of the smoothed ones, and the error plot
/// (beside `--out` unless it is stdout, or at `--plot`).
fn accuracy_and_plot(
    a: &Args,
    epochs: &[NavEpoch],
    smoothed: Option<&[NavEpoch]>,
    tr: &[(f64, [f64; 3])],
) -> anyhow::Result<(Option<Accuracy>, Option<Accuracy>)> {
    let errs = epoch_errors(epochs, tr);
    let acc = accuracy(&errs);
    if acc.is_none() {
        tracing::warn!("no navigation epoch lies inside the truth's time span");
    }
    let acc_smoothed = smoothed.and_then(|s| accuracy(&epoch_errors(s, tr)));
    let plot_path = a
        .plot
        .clone()
        .unwrap_or_else(|| sibling(&a.out, "errors.svg"));
    if a.out.as_os_str() != "-" || a.plot.is_some() {
        write(&plot_path, &plot::error_plot_svg(&errs))?;
    }
    Ok((acc, acc_smoothed))
}

/// Pseudoranges from a `track` CSV, or from a capture run through the receiver.
fn read_pseudoranges(path: &std::path::Path) -> anyhow::Result<Vec<navigator::track::TrackRow>> {
    if !super::track::is_capture(path) {
        return Ok(io::read_track(path)?);
    }
    tracing::info!(
        "{}: a capture: running the receiver (acquire -> track)",
        path.display()
    );
    let epochs = super::track::track_capture(path)?;
    Ok(epochs
        .iter()
        .map(cellnav::pipeline::navigation::track_row)
        .collect())
}

/// Sends the epochs over MAVLink as `stream` would, at the configured rate (paced so that a receiver
/// keeps up); returns what was sent.
fn send_mavlink(
    mut sink: cellnav::pipeline::mavlink_out::MavlinkSink,
    report: &std::sync::Mutex<cellnav::pipeline::mavlink_out::MavlinkCounts>,
    cfg: &cellnav::pipeline::mavlink_out::MavlinkConfig,
    epochs: &[NavEpoch],
    satellites: &[(f64, u8)],
) -> anyhow::Result<cellnav::pipeline::mavlink_out::MavlinkCounts> {
    use cellnav::pipeline::sink::Sink;
    let mut k = 0;
    for e in epochs {
        while k < satellites.len() && satellites[k].0 <= e.t_s {
            sink.gnss(satellites[k].0, Some(satellites[k].1))?;
            k += 1;
        }
        sink.nav(e)?;
    }
    sink.finish()?;
    let counts = *report
        .lock()
        .map_err(|_| anyhow::anyhow!("MAVLink counts"))?;
    tracing::info!(
        "MAVLink: {} GPS_INPUT, {} ODOMETRY, {} HEARTBEAT sent to {}",
        counts.gps_input,
        counts.odometry,
        counts.heartbeats,
        cfg.link_name()
    );
    Ok(counts)
}
