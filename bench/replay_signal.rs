//! Where the replay's signal level spends its time: one UAV capture of the built-in default scenario
//! (the shortest route, 15 PRB at 3.84 Msps, one tower through the ray-traced campus) split into channel
//! (ray traces and path interpolation), white noise, the rest of synthesis (the LTE grid, OFDM), acquisition
//! and tracking, on one thread. Run: `cargo bench --bench replay_signal`; it prints thread seconds per
//! phase and the capture's samples per second. `cellnav replay`'s report.json has the same split summed
//! over all its captures (`timings_s.signal_phases`).

use cellnav::replay::channel::{RayChannel, Receiver};
use cellnav::replay::flight::{ClockTrack, Trajectory, FRAME_S};
use cellnav::replay::measurement::TowerRadio;
use cellnav::replay::scenario::Scenario;
use cellnav::replay::signal::{run_capture, sample_rate, CaptureSpec};
use cellnav::replay::world::scene_for_replay;
use cellnav::replay::{radios, ray_options};
use channel::RayTracer;
use receiver::synth::Channel;
use std::sync::Arc;
use std::time::Instant;

/// OFDM symbols per second at the normal cyclic prefix: the synthesiser asks the channel once per symbol.
const SYMBOLS_PER_S: f64 = 14_000.0;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let s = Scenario::builtin_default()?;
    let f = &s.file;
    let ch = &f.channel;
    let tracer = Arc::new(RayTracer::try_new(
        Arc::new(scene_for_replay(&s.map, ch)?),
        ray_options(ch),
    )?);
    let towers: Vec<TowerRadio> = radios(&s);
    let traj = Arc::new(
        Trajectory::new(&[f.flight.start, f.flight.target], f.flight.speed_mps)
            .with_hover(f.flight.hover_s)
            .with_accel(f.flight.accel_mps2),
    );
    let duration_s = traj.duration_s() + 0.2;
    let frames = (duration_s / FRAME_S).ceil() as usize + 2;
    let clock = Arc::new(ClockTrack::new(
        frames,
        f.flight.clock_bias_m,
        f.flight.clock_drift_mps,
        f.filter.s_wdt_s,
        f.filter.s_wdtdot_per_s,
        1,
    ));
    // The channel alone, asked as the synthesiser asks it.
    let started = Instant::now();
    let mut paths = Vec::new();
    let mut n_paths = 0usize;
    for t in &towers {
        let mut c = RayChannel::new(
            tracer.clone(),
            t.pos,
            Receiver::Flying(traj.clone()),
            clock.clone(),
            t.clock_offset_s,
            ch.carrier_hz,
            ch.reference_distance_m,
        );
        let n = (duration_s * SYMBOLS_PER_S) as usize;
        for k in 0..n {
            c.paths_at(k as f64 / SYMBOLS_PER_S, &mut paths);
            n_paths += paths.len();
        }
    }
    let channel_s = started.elapsed().as_secs_f64();
    // The white noise alone, on as many samples as the capture has.
    let fs = sample_rate(&towers)?;
    let n_samples = (duration_s * fs) as usize;
    let mut buf = vec![num_complex::Complex32::default(); 3840 * 10];
    let mut awgn = receiver::synth::Awgn::new(1.0, 1);
    let started = Instant::now();
    for _ in 0..n_samples / buf.len() {
        awgn.add_to(&mut buf);
    }
    let noise_s = started.elapsed().as_secs_f64();
    let spec = CaptureSpec {
        towers: towers.clone(),
        rx: Receiver::Flying(traj.clone()),
        clock,
        duration_s,
        carrier_hz: ch.carrier_hz,
        snr_db_at_reference: ch.snr_db_at_reference,
        reference_distance_m: ch.reference_distance_m,
        t0_s: cellnav::replay::T0_UNIX_S,
        seed: 1,
    };
    let cap = run_capture(&spec, &tracer, &|_, _| {})?;
    let p = cap.phases;
    let total = cap.elapsed_s;
    println!(
        "replay signal path: one UAV capture of the default scenario, {duration_s:.1} s at {:.2} Msps ({} samples), \
         one thread",
        fs / 1e6,
        cap.samples
    );
    let row = |name: &str, t: f64| {
        println!(
            "  {name:<34} {t:7.2} s  {:5.1}%  {:6.1}x real time",
            100.0 * t / total,
            duration_s / t.max(1e-9)
        )
    };
    row("channel (traces, interpolation)", channel_s);
    row("synthesis: white noise", noise_s);
    row(
        "synthesis: LTE grid, OFDM, paths",
        (p.synthesis_s - channel_s - noise_s).max(0.0),
    );
    row("acquisition (80 ms)", p.acquisition_s);
    row("tracking", p.tracking_s);
    row(
        "other (window, rows)",
        (total - p.synthesis_s - p.acquisition_s - p.tracking_s).max(0.0),
    );
    row("total", total);
    println!(
        "  {:.1} Msamples/s; {} rows; {:.1} paths per channel call",
        cap.samples as f64 / total / 1e6,
        cap.rows.len(),
        n_paths as f64 / (duration_s * SYMBOLS_PER_S * towers.len() as f64)
    );
    Ok(())
}
