//! `cellnav`: LTE + GNSS navigation for UAVs with multipath-aware route planning.
//! This file only parses the command line and maps errors to exit codes; each command lives in `cli/`.

use clap::{Parser, Subcommand};
use std::process::ExitCode;

mod cli;

#[derive(Parser, Debug)]
#[command(
    name = "cellnav",
    version,
    about = "UAV navigation on LTE signals fused with GNSS, with multipath-aware route planning"
)]
struct Cli {
    /// Log level filter (error, warn, info, debug, trace); RUST_LOG overrides it.
    #[arg(long, global = true, default_value = "info")]
    log: String,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Describe an I/Q capture (SigMF, raw or WAV) as JSON.
    Info(cli::info::Args),
    /// Generate an LTE downlink capture with known truth (SigMF + NAME.truth.json).
    Synth(cli::synth::Args),
    /// Blind search for every LTE cell in a capture, with its MIB.
    Acquire(cli::acquire::Args),
    /// The LTE carriers in a wideband capture, each acquired: EARFCN, band, PCI, RSRP/RSRQ, ppm.
    Survey(cli::survey::Args),
    /// Track cells and write their pseudoranges (one row per cell per frame).
    Track(cli::track::Args),
    /// EKF over GNSS fixes and base-differenced LTE pseudoranges.
    Navigate(cli::navigate::Args),
    /// Plan a route that keeps the towers it uses in line of sight and clear of strong multipath.
    Plan(cli::plan::Args),
    /// Write a deterministic synthetic LoD2 city (CityJSON) and its towers (CSV) for planning at scale.
    GenCity(cli::gen_city::Args),
    /// Calibrate tau_min/tau_max from the receiver's own multipath bias (paper Section III.B).
    Calibrate(cli::calibrate::Args),
    /// Trace every path from one transmitter to a file of receivers (LOS, reflections, diffraction, ground).
    Trace(cli::trace::Args),
    /// Plan, fly the shortest and the planned route at signal level, and compare their errors.
    Replay(cli::replay::Args),
    /// Run the main job (the replay) on the built-in default scenario.
    Demo(cli::demo::Args),
    /// The live pipeline on threads: source -> acquisition -> tracking -> differencing -> EKF -> sinks.
    Stream(cli::stream::Args),
    /// Play a capture as a raw sample stream over TCP (the test double for a radio).
    Serve(cli::serve::Args),
    /// The base station: run the receiver and publish pseudoranges as JSON lines over TCP.
    Base(cli::base::Args),
    /// Missions for the autopilot: upload a QGroundControl .plan over MAVLink.
    Mission(cli::mission::Args),
}

/// The error and its causes on one line, each cause once (a cause already quoted by its parent's
/// message, as `path: reason` errors do, is not repeated).
fn one_line(e: &anyhow::Error) -> String {
    let mut msg = String::new();
    for cause in e.chain() {
        let s = cause.to_string().replace('\n', " ");
        if msg.contains(&s) {
            continue;
        }
        if !msg.is_empty() {
            msg.push_str(": ");
        }
        msg.push_str(&s);
    }
    msg
}

/// Exit codes (README "Exit codes"): bad input or usage.
const EXIT_BAD_INPUT: u8 = 2;
/// No route, or an infeasible planning request.
const EXIT_INFEASIBLE: u8 = 3;
/// Any other runtime failure (a connection lost, a disk full, a stage that failed).
const EXIT_RUNTIME: u8 = 1;
/// Interrupted by Ctrl-C (128 + SIGINT, the shells' convention).
const EXIT_INTERRUPTED: u8 = 130;

/// The exit code of an error, from the first cause in its chain that says which kind it is: an
/// infeasible request (planner), an interruption, or an I/O failure of the running system (a socket, a
/// full disk); everything else a user can cause (files, flags, formats) is bad input.
fn exit_code(e: &anyhow::Error) -> u8 {
    use std::io::ErrorKind;
    for cause in e.chain() {
        // A vehicle that refused or never answered is a runtime failure, not bad input.
        if cause
            .downcast_ref::<cli::mission::VehicleFailure>()
            .is_some()
        {
            return EXIT_RUNTIME;
        }
        if let Some(planner::Error::Infeasible(_)) = cause.downcast_ref::<planner::Error>() {
            return EXIT_INFEASIBLE;
        }
        if let Some(cellnav::Error::Interrupted) = cause.downcast_ref::<cellnav::Error>() {
            return EXIT_INTERRUPTED;
        }
        if let Some(io) = cause.downcast_ref::<std::io::Error>() {
            return match io.kind() {
                ErrorKind::NotFound
                | ErrorKind::PermissionDenied
                | ErrorKind::InvalidInput
                | ErrorKind::InvalidData
                | ErrorKind::UnexpectedEof
                | ErrorKind::AlreadyExists
                | ErrorKind::IsADirectory
                | ErrorKind::NotADirectory => EXIT_BAD_INPUT,
                _ => EXIT_RUNTIME,
            };
        }
    }
    EXIT_BAD_INPUT
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(
                e.kind(),
                ErrorKind::DisplayHelp
                    | ErrorKind::DisplayVersion
                    | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
            ) {
                e.exit();
            }
            // Usage errors on one line, exit 2 like every other user error.
            let text = e.to_string();
            let head: Vec<&str> = text
                .lines()
                .take_while(|l| !l.trim().is_empty() && !l.starts_with("Usage:"))
                .map(str::trim)
                .collect();
            let head = head.join(" ");
            let head = head.strip_prefix("error: ").unwrap_or(&head);
            eprintln!("error: {head} (see 'cellnav --help')");
            return ExitCode::from(EXIT_BAD_INPUT);
        }
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(&cli.log));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .init();
    let result = match cli.command {
        Command::Info(a) => cli::info::run(a),
        Command::Synth(a) => cli::synth::run(a),
        Command::Acquire(a) => cli::acquire::run(a),
        Command::Survey(a) => cli::survey::run(a),
        Command::Track(a) => cli::track::run(a),
        Command::Navigate(a) => cli::navigate::run(a),
        Command::Plan(a) => cli::plan::run(a),
        Command::GenCity(a) => cli::gen_city::run(a),
        Command::Calibrate(a) => cli::calibrate::run(a),
        Command::Trace(a) => cli::trace::run(a),
        Command::Replay(a) => cli::replay::run(a),
        Command::Demo(a) => cli::demo::run(a),
        Command::Stream(a) => cli::stream::run(a),
        Command::Serve(a) => cli::serve::run(a),
        Command::Base(a) => cli::base::run(a),
        Command::Mission(a) => cli::mission::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", one_line(&e));
            ExitCode::from(exit_code(&e))
        }
    }
}
