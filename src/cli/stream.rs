//! `cellnav stream`: the live pipeline (source -> acquisition -> tracking -> differencing -> EKF ->
//! sinks, on threads) from a capture file, stdin, a FIFO, TCP or a USRP; writes the `track` CSV and the
//! navigation CSV as it goes, and `NAV.summary.json` at the end. Ctrl-C stops it with outputs flushed.

use anyhow::Context;
use cellnav::pipeline::base_auth::{LinkKey, REPLAY_WINDOW_S};
use cellnav::pipeline::{self, sink::CsvSink, BaseInput, BaseSubscription, Config, NavSetup};
use geodesy::EnuFrame;
use navigator::model::{FilterConfig, OffTablePolicy};
use navigator::online::OnlineNavigator;
use navigator::{io, track::TrackRow};
use receiver::iq::{Datatype, RawOptions};
use receiver::source::{self, FileSource, SampleSource, SourceSpec, StreamInfo, TcpPolicy};
use receiver::time::Timestamp;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// The source options shared by `stream` and `base`.
#[derive(clap::Args, Debug, Clone)]
pub struct SourceArgs {
    /// Raw streams and files: sample format (sc16, fc32, fc64, sc8, cu8).
    #[arg(long)]
    pub format: Option<String>,
    /// Raw streams and files: sample rate, Hz.
    #[arg(long)]
    pub rate: Option<f64>,
    /// Raw streams and files: centre frequency, Hz.
    #[arg(long)]
    pub freq: Option<f64>,
    /// Raw streams: UTC time of the first sample (RFC 3339); default the host clock at the first byte.
    #[arg(long)]
    pub start_time: Option<String>,
    /// Never drop samples: hold a live source back instead (for streams replayed from files).
    #[arg(long)]
    pub no_drop: bool,
    /// Queue length between stages, ms of samples (bounds memory: 8 bytes a sample per queue).
    #[arg(long, default_value_t = 2000.0)]
    pub buffer_ms: f64,
    /// No live statistics line on stderr.
    #[arg(long)]
    pub quiet: bool,
    /// Live sources: once the cells are found, track from the newest samples instead of working off
    /// those queued during the first search (no late rows at start; the first ~0.5 s give no rows, so
    /// the output no longer equals offline `navigate`).
    #[arg(long)]
    pub live_start: bool,
}

/// Arguments of `cellnav stream`.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Examples:\n  cellnav stream --source uav.sigmf-meta --out-pr pr.csv\n  \
    cellnav stream --source tcp://127.0.0.1:5555 --format sc16 --rate 7680000 --freq 1955e6 \\\n    \
    --gnss gnss.csv --towers towers.csv --base tcp://127.0.0.1:6000 --base-key-file base.key --out nav.csv\n\n\
    Sources: tcp://HOST:PORT (raw samples; --format, --rate), uhd:ARGS (USRP, feature `uhd`),\n\
    - (stdin, raw), a FIFO (raw), or a capture file (SigMF, WAV, raw with --format/--rate).\n\
    TCP: connecting is retried for 10 s; the peer closing ends the stream; 5 s without data ends it."
)]
pub struct Args {
    /// Where the samples come from.
    #[arg(long)]
    pub source: String,
    #[command(flatten)]
    pub src: SourceArgs,
    /// UHD sources: gain, dB.
    #[arg(long)]
    pub gain: Option<f64>,
    /// UHD sources: antenna port (e.g. RX2).
    #[arg(long)]
    pub antenna: Option<String>,
    /// Pseudorange CSV (`track` form) written as it goes ('-' for stdout).
    #[arg(long)]
    pub out_pr: Option<PathBuf>,
    /// Navigation CSV written as it goes; needs --gnss, --towers, --base.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// GNSS fixes: a file (as navigate), or live: udp://HOST:PORT, tcp://HOST:PORT,
    /// serial:DEVICE[:BAUD] or a FIFO (NMEA 0183), gpsd://HOST:PORT, mavlink:udpin:HOST:PORT.
    #[arg(long)]
    pub gnss: Option<String>,
    /// Towers CSV (as navigate).
    #[arg(long)]
    pub towers: Option<PathBuf>,
    /// Base pseudoranges: tcp://HOST:PORT of a `cellnav base`, a `track` CSV, or a base capture.
    #[arg(long)]
    pub base: Option<String>,
    /// The base link's pre-shared key (a file only its owner may read; the same as `base --key-file`):
    /// every line is then authenticated, and forged, altered, replayed or stale lines are refused.
    #[arg(long)]
    pub base_key_file: Option<PathBuf>,
    /// Surveyed base position x,y,z, ENU m (from the base link's hello if omitted there).
    #[arg(long, allow_hyphen_values = true)]
    pub base_position: Option<String>,
    /// The base's clock offset c*dt_base, m.
    #[arg(long, allow_hyphen_values = true)]
    pub base_clock_m: Option<f64>,
    /// The planner's table CSV (as navigate).
    #[arg(long)]
    pub table: Option<PathBuf>,
    /// Distance to the nearest table row beyond which the position is off the table, m.
    #[arg(long, allow_hyphen_values = true)]
    pub table_radius: Option<f64>,
    /// Off the table: use-all or exclude-all.
    #[arg(long)]
    pub off_table: Option<String>,
    /// Filter configuration JSON (as navigate).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// ENU origin lat,lon,alt for lon/lat inputs.
    #[arg(long, allow_hyphen_values = true)]
    pub origin: Option<String>,
    /// The frame's origin from a summary.json (`plan`'s): instead of --origin.
    #[arg(long)]
    pub frame: Option<PathBuf>,
    /// The UTC date of NMEA GGA fixes from a file without RMC, YYYY-MM-DD.
    #[arg(long)]
    pub nmea_date: Option<String>,
    #[command(flatten)]
    pub mav: super::flight_args::MavlinkArgs,
}

/// The navigation part of `stream`: the setup, its frame, and a live GNSS source if any.
pub struct Nav {
    pub setup: NavSetup,
    pub frame: Option<EnuFrame>,
    pub live: Option<cellnav::flight::gnss_spec::GnssSpec>,
    /// Satellites of file fixes (time, count), for the MAVLink output.
    pub satellites: Vec<(f64, u8)>,
}

/// Opens `--source` with its options; returns the source and whether it is live.
pub fn open_source(
    spec_text: &str,
    a: &SourceArgs,
    gain: Option<f64>,
    antenna: Option<&str>,
) -> anyhow::Result<(Box<dyn SampleSource>, Option<Timestamp>)> {
    let spec = SourceSpec::parse(spec_text)?;
    let start = a
        .start_time
        .as_deref()
        .map(|s| {
            Timestamp::parse_rfc3339(s).ok_or_else(|| {
                anyhow::anyhow!("--start-time {s:?}: expected RFC 3339, e.g. 2026-12-01T12:00:00Z")
            })
        })
        .transpose()?;
    if !(a.buffer_ms.is_finite() && a.buffer_ms > 0.0) {
        anyhow::bail!("--buffer-ms {}: must be > 0", a.buffer_ms);
    }
    let raw_info = |name: String| -> anyhow::Result<StreamInfo> {
        let (Some(f), Some(rate)) = (&a.format, a.rate) else {
            anyhow::bail!("{name}: a raw stream needs --format F and --rate HZ");
        };
        if !(rate.is_finite() && rate > 0.0) {
            anyhow::bail!("--rate {rate}: must be > 0");
        }
        Ok(StreamInfo {
            name,
            sample_rate: rate,
            center_frequency: a.freq,
            datatype: Datatype::parse_raw(f)?,
            live: true,
        })
    };
    let src: Box<dyn SampleSource> = match &spec {
        SourceSpec::File(p) => {
            let raw = match (&a.format, a.rate) {
                (Some(f), Some(rate)) => Some(RawOptions {
                    format: Datatype::parse_raw(f)?,
                    sample_rate: rate,
                    center_frequency: a.freq,
                }),
                (None, None) => None,
                _ => anyhow::bail!("{}: --format and --rate go together", p.display()),
            };
            let r = receiver::iq::open(p, raw.as_ref())?;
            let fsrc = FileSource::new(r);
            let start = start.or(fsrc.datetime());
            return Ok((Box::new(fsrc), start));
        }
        SourceSpec::Stdin => Box::new(source::ByteStream::new(
            std::io::stdin(),
            raw_info("stdin".into())?,
            start,
            None,
        )),
        SourceSpec::Fifo(p) => {
            let f = std::fs::File::open(p).with_context(|| p.display().to_string())?;
            Box::new(source::ByteStream::new(
                f,
                raw_info(p.display().to_string())?,
                start,
                None,
            ))
        }
        SourceSpec::Tcp(hp) => Box::new(source::connect(
            hp,
            raw_info(format!("tcp://{hp}"))?,
            start,
            &TcpPolicy::default(),
        )?),
        SourceSpec::Uhd(args) => open_uhd(args, a, gain, antenna)?,
    };
    Ok((src, start))
}

#[cfg(feature = "uhd")]
fn open_uhd(
    args: &str,
    a: &SourceArgs,
    gain: Option<f64>,
    antenna: Option<&str>,
) -> anyhow::Result<Box<dyn SampleSource>> {
    let (Some(rate), Some(freq)) = (a.rate, a.freq) else {
        anyhow::bail!("uhd:{args}: needs --rate HZ and --freq HZ");
    };
    Ok(Box::new(receiver::source::uhd::UhdSource::open(
        &receiver::source::uhd::UhdConfig {
            args: args.to_string(),
            rate,
            freq,
            gain,
            antenna: antenna.map(str::to_string),
        },
    )?))
}

#[cfg(not(feature = "uhd"))]
fn open_uhd(
    args: &str,
    _a: &SourceArgs,
    _gain: Option<f64>,
    _antenna: Option<&str>,
) -> anyhow::Result<Box<dyn SampleSource>> {
    anyhow::bail!(
        "--source uhd:{args}: this cellnav was built without USRP support (build with --features uhd)"
    )
}

/// The pipeline configuration from the source options.
pub fn config(a: &SourceArgs, live: bool, start: Option<Timestamp>) -> Config {
    Config {
        buffer_s: a.buffer_ms * 1e-3,
        drop_when_behind: live && !a.no_drop,
        start_time: start,
        stats_every: (!a.quiet).then_some(std::time::Duration::from_secs(1)),
        live_start: live && a.live_start,
        ..Config::default()
    }
}

/// Ctrl-C sets the returned flag (the pipeline then flushes and ends; exit 130).
pub fn ctrl_c_flag() -> Arc<AtomicBool> {
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    if let Err(e) = ctrlc::set_handler(move || s.store(true, Ordering::Relaxed)) {
        tracing::warn!("Ctrl-C handler not installed: {e}");
    }
    stop
}

fn base_rows(path: &Path) -> anyhow::Result<Vec<TrackRow>> {
    if !super::track::is_capture(path) {
        return Ok(io::read_track(path)?);
    }
    tracing::info!(
        "{}: a base capture: running the receiver first",
        path.display()
    );
    let epochs = super::track::track_capture(path)?;
    Ok(epochs.iter().map(pipeline::navigation::track_row).collect())
}

/// The fixes of a GNSS file (with the satellites at each), or a live source (its fixes come while
/// streaming; lat/lon, so a frame is needed).
#[allow(clippy::type_complexity)]
fn gnss_input(
    spec: cellnav::flight::gnss_spec::GnssSpec,
    gnss: &str,
    frame: Option<&EnuFrame>,
    day: Option<i64>,
) -> anyhow::Result<(
    Vec<navigator::ekf::GnssFix>,
    Vec<(f64, u8)>,
    Option<cellnav::flight::gnss_spec::GnssSpec>,
)> {
    Ok(match spec {
        cellnav::flight::gnss_spec::GnssSpec::File(p) => {
            let g = io::read_gnss_meta(&p, frame, day)?;
            if g.fixes.is_empty() {
                anyhow::bail!(
                    "{}: no GNSS fix: the filter initialises from the first one",
                    p.display()
                );
            }
            let sats = g
                .fixes
                .iter()
                .zip(&g.satellites)
                .filter_map(|(f, s)| s.map(|n| (f.t_s, n)))
                .collect();
            (g.fixes, sats, None)
        }
        live => {
            if frame.is_none() {
                anyhow::bail!("--gnss {gnss}: live fixes are lat/lon: give --origin or --frame");
            }
            (Vec::new(), Vec::new(), Some(live))
        }
    })
}

/// `--base`: a `tcp://` link (with `--base-key-file`, authenticated) or a file of base rows.
fn base_input(a: &Args, base: &str, has_base_position: bool) -> anyhow::Result<BaseInput> {
    let key = a
        .base_key_file
        .as_deref()
        .map(|p| LinkKey::from_file(p).context("--base-key-file"))
        .transpose()?;
    if key.is_some() && !base.starts_with("tcp://") {
        anyhow::bail!("--base-key-file is for a tcp:// base link; --base {base:?} is a file");
    }
    Ok(if let Some(hp) = base.strip_prefix("tcp://") {
        SourceSpec::parse(base).with_context(|| "--base".to_string())?;
        BaseInput::Tcp(BaseSubscription {
            hostport: hp.trim_end_matches('/').to_string(),
            policy: TcpPolicy::default(),
            key,
            window_s: REPLAY_WINDOW_S,
        })
    } else if base.contains("://") {
        anyhow::bail!("--base {base:?}: expected tcp://HOST:PORT or a file");
    } else {
        if !has_base_position {
            anyhow::bail!("--base {base}: a base file needs --base-position x,y,z");
        }
        BaseInput::Rows(base_rows(Path::new(base))?)
    })
}

fn nav_setup(a: &Args) -> anyhow::Result<Option<Nav>> {
    if a.out.is_none() {
        for (set, flag) in [
            (a.gnss.is_some(), "--gnss"),
            (a.towers.is_some(), "--towers"),
            (a.base.is_some(), "--base"),
        ] {
            if set {
                anyhow::bail!("{flag} is for navigation: give --out NAV.csv too");
            }
        }
        return Ok(None);
    }
    let (Some(gnss), Some(towers), Some(base)) = (&a.gnss, &a.towers, &a.base) else {
        anyhow::bail!("--out (navigation) needs --gnss, --towers and --base");
    };
    let origin_frame = super::numbers::origin(a.origin.as_deref())?.map(EnuFrame::new);
    let frame = super::flight_args::frame(origin_frame, a.frame.as_deref())?;
    let mut cfg = match &a.config {
        Some(p) => serde_json::from_str::<FilterConfig>(&io::read_text(p)?)
            .with_context(|| format!("{}: not a valid filter configuration", p.display()))?,
        None => FilterConfig::default(),
    };
    if let Some(r) = a.table_radius {
        cfg.table_radius_m = r;
    }
    match a.off_table.as_deref() {
        Some("use-all") => cfg.off_table = OffTablePolicy::UseAll,
        Some("exclude-all") => cfg.off_table = OffTablePolicy::ExcludeAll,
        Some(o) => anyhow::bail!("--off-table {o:?}: use-all or exclude-all"),
        None => {}
    }
    let model = cfg.validate()?;
    let spec = cellnav::flight::gnss_spec::GnssSpec::parse(gnss)?;
    let day = a
        .nmea_date
        .as_deref()
        .map(super::navigate::day_from_date)
        .transpose()?;
    let (gnss, satellites, live) = gnss_input(spec, gnss, frame.as_ref(), day)?;
    let towers = io::read_towers(towers, frame.as_ref())?;
    let table = a.table.as_deref().map(io::read_table).transpose()?;
    let base_clock = a.base_clock_m.unwrap_or(0.0);
    if !base_clock.is_finite() {
        anyhow::bail!("--base-clock-m {base_clock}: must be finite");
    }
    let base_pos = a
        .base_position
        .as_deref()
        .map(|s| super::numbers::floats::<3>(s, "--base-position"))
        .transpose()?;
    let input = base_input(a, base, base_pos.is_some())?;
    let navigator = OnlineNavigator::new(
        model,
        towers,
        base_pos.unwrap_or([0.0; 3]),
        base_clock,
        table,
    );
    Ok(Some(Nav {
        setup: NavSetup {
            navigator,
            gnss,
            base: input,
        },
        frame,
        live,
        satellites,
    }))
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let nav = nav_setup(&a)?;
    let mav_key = a.mav.signing.key()?;
    let gnss_mavlink = matches!(
        nav.as_ref().and_then(|n| n.live.as_ref()),
        Some(cellnav::flight::gnss_spec::GnssSpec::MavlinkUdpIn(_))
    );
    if mav_key.is_some() && a.mav.mavlink.is_none() && !gnss_mavlink {
        anyhow::bail!(
            "--mavlink-key-file signs the MAVLink output and checks MAVLink GNSS: give --mavlink or \
             --gnss mavlink:udpin:HOST:PORT"
        );
    }
    let (src, start) = open_source(&a.source, &a.src, a.gain, a.antenna.as_deref())?;
    if a.out.is_none() && a.out_pr.is_none() {
        tracing::warn!("neither --out nor --out-pr: results are only counted");
    }
    let live = src.info().live;
    let cfg = config(&a.src, live, start);
    let frame = nav.as_ref().and_then(|n| n.frame);
    let mav = a.mav.config(frame.as_ref(), live, mav_key.as_ref())?;
    if mav.is_some() && nav.is_none() {
        anyhow::bail!("--mavlink sends the navigation solution: give --out NAV.csv and its inputs");
    }
    let csv = CsvSink::new(a.out_pr.as_deref(), a.out.as_deref())?;
    let mav_counts = std::sync::Arc::new(std::sync::Mutex::new(Default::default()));
    let sink: Box<dyn cellnav::pipeline::sink::Sink> = match &mav {
        Some(m) => {
            let mut s = cellnav::pipeline::mavlink_out::MavlinkSink::new(
                Box::new(csv),
                m,
                mav_counts.clone(),
            )?;
            for &(t, n) in nav.iter().flat_map(|n| n.satellites.iter()) {
                s.stage_mut().gnss(t, Some(n));
            }
            Box::new(s)
        }
        None => Box::new(csv),
    };
    let live_gnss = nav
        .as_ref()
        .and_then(|n| n.live.clone().zip(n.frame))
        .map(|(spec, frame)| cellnav::pipeline::gnss_in::GnssConfig {
            spec,
            frame,
            // GGAs before the first RMC take the stream's start day (the capture's, or today's).
            start_day: Some(
                start
                    .map(|t| t.as_f64())
                    .unwrap_or_else(|| {
                        std::time::SystemTime::now()
                            .duration_since(std::time::UNIX_EPOCH)
                            .map_or(0.0, |d| d.as_secs_f64())
                    })
                    .div_euclid(86_400.0) as i64
                    * 86_400,
            ),
            // Only a MAVLink source can be signed; NMEA and gpsd have no authentication.
            key: mav_key.clone().filter(|_| gnss_mavlink),
        });
    let stop = ctrl_c_flag();
    let rep = pipeline::run_with(src, &cfg, nav.map(|n| n.setup), live_gnss, sink, stop)?;
    let s = &rep.stats;
    eprintln!("{}", s.line(&Default::default(), rep.wall_s));
    if let Some(out) = &a.out {
        if out.as_os_str() != "-" {
            let stem = out
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            let path = out.with_file_name(format!("{stem}.summary.json"));
            let summary = serde_json::json!({
                "epochs": s.nav_epochs,
                "counters": rep.counters,
                "rejections": rep.rejections,
                "pipeline": s,
                "interrupted": rep.interrupted,
                "end": rep.end.map(|e| e.to_string()),
                "wall_s": rep.wall_s,
                "origin": super::flight_args::origin_json(frame.as_ref()),
                "gnss_live": rep.gnss_live,
                "mavlink": mav.as_ref().and_then(|_| mav_counts.lock().ok().map(|c| *c)),
            });
            std::fs::write(&path, serde_json::to_string_pretty(&summary)?)
                .with_context(|| format!("writing {}", path.display()))?;
        }
    }
    if rep.interrupted {
        // Everything done is flushed and summarised; the exit code says it was cut short.
        return Err(cellnav::Error::Interrupted.into());
    }
    Ok(())
}
