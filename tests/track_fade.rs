//! Loss of lock and re-acquisition (issue 4, 3e and 4.1): a cell faded out for 2 s and restored is
//! declared lost within 200 ms, gives no pseudorange while gone, and is locked again within 500 ms of
//! its return, both when it returns at its old timing (the widened window finds it) and when it
//! returns far outside that window (the PSS search finds it).

mod track_common;

use num_complex::Complex64;
use receiver::synth::{Channel, Path};
use receiver::track::{LockEvent, TrackConfig};
use track_common::{cell, config, engine_with_channel, start_from_truth, track_stream};

const C: f64 = 299_792_458.0;
const FS: f64 = 1.92e6;
const FADE_FROM_S: f64 = 1.0;
const FADE_UNTIL_S: f64 = 3.0;
/// Bulk delay of the cell, samples.
const DELAY: f64 = 20.3;

/// The cell at `DELAY` samples, faded by 80 dB (gone under the noise) over [1 s, 3 s) of transmit
/// time, and `jump` samples later after the fade.
struct Fade {
    jump: f64,
}

impl Channel for Fade {
    fn paths_at(&mut self, t: f64, out: &mut Vec<Path>) {
        out.clear();
        let faded = (FADE_FROM_S..FADE_UNTIL_S).contains(&t);
        let d = if t >= FADE_UNTIL_S {
            DELAY + self.jump
        } else {
            DELAY
        };
        out.push(Path {
            delay_s: d / FS,
            gain: Complex64::new(if faded { 1e-4 } else { 1.0 }, 0.0),
        });
    }
}

/// Runs the fade with a timing `jump` (samples) at the return and checks the figures.
fn fade_and_return(jump: f64) {
    let c = cell(3, 6, DELAY);
    let cfg = config(vec![c], 4_000.0, Some(3.0), None);
    let (mut synth, truth) = engine_with_channel(&cfg, 0, Box::new(Fade { jump }));
    assert_eq!(truth.sample_rate, FS);
    let start = start_from_truth(&truth, 0, 0.3, 0.0);
    let track_cfg = TrackConfig::default();
    let frames = track_stream(&mut synth, FS, None, &[start], &track_cfg)
        .pop()
        .expect("one tracker");
    let t_of = |sample: u64| sample as f64 / FS;
    let lost: Vec<f64> = frames
        .iter()
        .filter_map(|f| match f.1 {
            Some(LockEvent::Lost {
                frame_start_sample, ..
            }) => Some(t_of(frame_start_sample)),
            _ => None,
        })
        .collect();
    let locked: Vec<f64> = frames
        .iter()
        .filter_map(|f| match f.1 {
            Some(LockEvent::Locked {
                frame_start_sample, ..
            }) => Some(t_of(frame_start_sample)),
            _ => None,
        })
        .collect();
    println!("jump {jump}: lost at {lost:?} s, locked at {locked:?} s");
    assert_eq!(lost.len(), 1, "one loss: {lost:?}");
    assert!(
        lost[0] > FADE_FROM_S && lost[0] - FADE_FROM_S <= 0.2,
        "loss declared {:.3} s after the fade",
        lost[0] - FADE_FROM_S
    );
    let relock = locked
        .iter()
        .find(|&&t| t >= FADE_UNTIL_S)
        .copied()
        .expect("locked again after the return");
    assert!(
        relock - FADE_UNTIL_S <= 0.5,
        "locked again {:.3} s after the return",
        relock - FADE_UNTIL_S
    );
    // No pseudorange from a frame inside the fade.
    let during: Vec<f64> = frames
        .iter()
        .filter_map(|f| f.0.as_ref())
        .map(|e| e.frame_start_sample / FS)
        .filter(|&t| t > FADE_FROM_S + 0.011 && t < FADE_UNTIL_S - 0.011)
        .collect();
    assert!(during.is_empty(), "epochs while faded at {during:?} s");
    // Locked epochs after the return measure the new range.
    let after: Vec<f64> = frames
        .iter()
        .filter_map(|f| f.0.as_ref())
        .filter(|e| e.locked && e.frame_start_sample / FS > relock)
        .map(|e| e.pseudorange_m)
        .collect();
    assert!(
        after.len() >= 30,
        "{} locked epochs after the return",
        after.len()
    );
    let want = (DELAY + jump) / FS * C;
    let mean = after.iter().sum::<f64>() / after.len() as f64;
    assert!(
        (mean - want).abs() < 5.0,
        "after the return: {mean} m, truth {want} m"
    );
    let n = frames.len();
    assert!(frames[n - 20..]
        .iter()
        .all(|f| f.0.as_ref().is_some_and(|e| e.locked)));
}

#[test]
fn fade_of_two_seconds_lost_within_200_ms_relocked_within_500_ms() {
    fade_and_return(0.0);
}

/// The cell returns 150 samples (78 us) later: outside the widened window (one CP, 9 samples), so
/// only the PSS search can find it.
#[test]
fn cell_returning_outside_the_window_is_reacquired_by_pss_search() {
    fade_and_return(150.0);
}
