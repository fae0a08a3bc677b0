//! Tracking under UAV dynamics (issue 4, 3d): a cell whose range grows at 20 m/s and accelerates at
//! 5 m/s^2, 25 PRB, per-RE SNR 0 dB: the tracker stays locked and the pseudorange error is <= 1 m RMS.

use crate::track_common;

use num_complex::Complex64;
use receiver::synth::{Channel, Path};
use receiver::track::{TrackCell, TrackConfig};
use track_common::{cell, config, engine_with_channel, track_stream};

const C: f64 = 299_792_458.0;
const FC: f64 = 1.8e9;
const R0_M: f64 = 1_500.0;
const V0: f64 = 20.0;
const ACC: f64 = 5.0;

/// Range r(t) = r0 + v t + a t^2 / 2 (t the transmit time): delay r(t)/c, and the carrier phase of
/// the acceleration term (the constant Doppler -v fc / c is the cell's rotation).
struct Uav;

impl Channel for Uav {
    fn paths_at(&mut self, t: f64, out: &mut Vec<Path>) {
        out.clear();
        let r = R0_M + V0 * t + 0.5 * ACC * t * t;
        let cycles = (FC * 0.5 * ACC * t * t / C).rem_euclid(1.0);
        out.push(Path {
            delay_s: r / C,
            gain: Complex64::from_polar(1.0, -std::f64::consts::TAU * cycles),
        });
    }
}

#[test]
fn uav_doppler_profile_stays_locked_within_a_metre_rms() {
    let mut c = cell(7, 25, 0.0);
    c.doppler = -V0 * FC / C;
    let cfg = config(vec![c.clone()], 3_000.0, Some(0.0), Some(FC));
    let (mut synth, truth) = engine_with_channel(&cfg, 0, Box::new(Uav));
    let fs = truth.sample_rate;
    // Start as acquisition would leave it: a third of a sample and 40 Hz off.
    let start = TrackCell {
        pci: 7,
        n_rb: 25,
        ports: 1,
        cp: c.cp,
        frame_start_sample: R0_M / C * fs + 0.3,
        sfn: 0,
        cfo_hz: c.doppler + 40.0,
    };
    let frames = track_stream(&mut synth, fs, Some(FC), &[start], &TrackConfig::default())
        .pop()
        .expect("one tracker");
    assert!(frames.len() >= 290, "{} frames", frames.len());
    let mut sq = 0.0;
    let mut n = 0usize;
    let mut unlocked = Vec::new();
    for (i, (e, _)) in frames.iter().enumerate().skip(5) {
        match e {
            Some(e) if e.locked => {
                let t = 0.01 * f64::from(e.sfn);
                let truth = R0_M + V0 * t + 0.5 * ACC * t * t;
                sq += (e.pseudorange_m - truth).powi(2);
                n += 1;
            }
            _ => unlocked.push(i),
        }
    }
    let rms = (sq / n.max(1) as f64).sqrt();
    let last = frames
        .iter()
        .rev()
        .find_map(|f| f.0.as_ref())
        .expect("epochs");
    println!(
        "dynamics: {n} locked frames, rms {rms:.3} m, unlocked frames {unlocked:?}, final Doppler {:.1} Hz (truth {:.1} Hz)",
        last.doppler_hz,
        -(V0 + ACC * 0.01 * f64::from(last.sfn)) * FC / C
    );
    assert!(
        unlocked.is_empty(),
        "frames without a locked measurement: {unlocked:?}"
    );
    assert!(rms <= 1.0, "pseudorange error {rms} m RMS");
}
