//! Loss of lock and re-acquisition (issue 4, 3e and 4.1): a cell faded out for 2 s and restored is
//! declared lost within 200 ms, gives no pseudorange while gone, and is locked again within 500 ms of
//! its return, both when it returns at its old timing (the widened window finds it) and when it
//! returns far outside that window (the PSS search finds it). After the return the SFN is read again
//! from the MIB: a frame count gone wrong is reported and corrected (issue 4, re-acquisition).

use crate::track_common;

use num_complex::Complex64;
use receiver::synth::{Channel, Path};
use receiver::track::{LockEvent, TrackConfig, TrackEvent};
use track_common::{
    cell, config, engine_with_channel, start_from_truth, track_stream, track_stream_events,
};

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

/// A tracker whose frame count is 5 frames off (as a cell lost for longer than the count could
/// follow would leave it): the MIB read at the first measured frame after the return reports the
/// mismatch as an event and its SFN is used from then on; before the loss the count is trusted.
#[test]
fn sfn_is_read_again_from_the_mib_after_reacquisition() {
    let c = cell(3, 6, DELAY);
    let cfg = config(vec![c], 4_000.0, Some(3.0), None);
    let (mut synth, truth) = engine_with_channel(&cfg, 0, Box::new(Fade { jump: 150.0 }));
    let mut start = start_from_truth(&truth, 0, 0.3, 0.0);
    let true_sfn0 = start.sfn;
    start.sfn = (true_sfn0 + 5) % 1024;
    let (frames, events) =
        track_stream_events(&mut synth, FS, None, &[start], &TrackConfig::default());
    let (frames, events) = (&frames[0], &events[0]);
    println!("events: {events:?}");
    // Frame i of the tracker is frame i of the capture (it started at the first frame).
    let true_sfn = |i: usize| ((usize::from(true_sfn0) + i) % 1024) as u16;
    let mismatches: Vec<&(usize, TrackEvent)> = events
        .iter()
        .filter(|e| matches!(e.1, TrackEvent::SfnMismatch { .. }))
        .collect();
    assert_eq!(mismatches.len(), 1, "{events:?}");
    let (
        i,
        TrackEvent::SfnMismatch {
            counted, decoded, ..
        },
    ) = *mismatches[0]
    else {
        unreachable!("filtered above")
    };
    assert_eq!(decoded, true_sfn(i), "decoded at frame {i}");
    assert_eq!(counted, (true_sfn(i) + 5) % 1024);
    let t = i as f64 * 0.01;
    assert!(
        t >= FADE_UNTIL_S && t - FADE_UNTIL_S <= 0.5,
        "re-read at {t:.2} s"
    );
    // Before the loss the (wrong) count is what the epochs carry; after the re-read, the truth.
    for (k, f) in frames.iter().enumerate() {
        if let Some(e) = &f.0 {
            let want = if k < i {
                (true_sfn(k) + 5) % 1024
            } else {
                true_sfn(k)
            };
            assert_eq!(e.sfn, want, "frame {k}");
        }
    }
    assert!(frames[i..].iter().filter(|f| f.0.is_some()).count() >= 30);
}
