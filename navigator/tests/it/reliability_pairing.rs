//! Issue 9 item 8: base and UAV misaligned. Base epochs delayed (arriving out of order), missing,
//! duplicated, reordered and stale (the same SFN from another 10.24 s period), over a flight longer
//! than an SFN period so every SFN recurs: differencing happens only on equal PCI, SFN and period,
//! every skip is counted, and no mismatched pair is ever used.
#![allow(clippy::unwrap_used)] // Tests may unwrap (project rules).

use navigator::pairing::pair;
use navigator::track::TrackRow;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};

const PCIS: [u16; 4] = [17, 250, 301, 77];
/// 35 s of frames: every SFN occurs three or four times.
const FRAMES: usize = 3500;

fn row(k: usize, pci: u16, rho: f64) -> TrackRow {
    TrackRow {
        t_s: 1_765_000_000.0 + 0.01 * k as f64,
        pci,
        sfn: (k % 1024) as u16,
        frame_start_sample: 0.0,
        pseudorange_m: rho,
        doppler_hz: 0.0,
        cn0_dbhz: 45.0,
        locked: true,
        sigma_m: 1.0,
    }
}

/// The true difference of frame k of a PCI: unique per (pci, k), so a wrong pair cannot match it.
fn truth(pci: u16, k: usize) -> f64 {
    pci as f64 * 1000.0 + k as f64 * 0.125
}

#[test]
fn misaligned_base_epochs_are_never_paired_wrongly_and_all_are_counted() {
    for seed in 0..5u64 {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let mut uav = Vec::new();
        let mut base = Vec::new();
        // Base rows per (pci, k) after the faults, to know what each UAV row should meet.
        let mut copies = std::collections::HashMap::new();
        for k in 0..FRAMES {
            for &pci in &PCIS {
                let b_rho = 5000.0 + rng.gen_range(-100.0..100.0);
                uav.push(row(k, pci, b_rho + truth(pci, k)));
                let r: f64 = rng.gen();
                let n = if r < 0.05 {
                    0 // missing
                } else if r < 0.08 {
                    2 // duplicated
                } else {
                    1
                };
                for _ in 0..n {
                    base.push(row(k, pci, b_rho));
                }
                copies.insert((pci, k), n);
            }
        }
        // Delayed: a tenth of the base rows arrive up to 2 s late (moved later in the stream).
        let len = base.len();
        for _ in 0..len / 10 {
            let i = rng.gen_range(0..len);
            let j = (i + rng.gen_range(1..800)).min(len - 1);
            let r = base.remove(i);
            base.insert(j, r);
        }
        // Reordered: shuffled within blocks of 64 rows.
        for chunk in base.chunks_mut(64) {
            chunk.shuffle(&mut rng);
        }
        let (pairs, st) = pair(&uav, &base);
        // No mismatched pair: every difference is the truth of its own PCI and frame.
        for p in &pairs {
            let k = ((p.t_s - 1_765_000_000.0) / 0.01).round() as usize;
            assert_eq!(p.sfn as usize, k % 1024);
            assert!(
                (p.drho_m - truth(p.pci, k)).abs() < 1e-6,
                "seed {seed}: PCI {} frame {k} paired to {} (truth {})",
                p.pci,
                p.drho_m,
                truth(p.pci, k)
            );
        }
        // Exactly the frames whose base arrived once are paired; the others are counted as skipped.
        let once = copies.values().filter(|&&n| n == 1).count();
        let twice = copies.values().filter(|&&n| n == 2).count();
        let none = copies.values().filter(|&&n| n == 0).count();
        assert_eq!(st.paired, once, "seed {seed}: {st:?}");
        assert_eq!(st.duplicate_base, twice, "seed {seed}: {st:?}");
        // A missing frame is "stale" when the same PCI and SFN exists from another period, "missing"
        // when it exists nowhere.
        assert_eq!(st.missing_base + st.stale_base, none, "seed {seed}: {st:?}");
        assert_eq!(
            st.paired + st.duplicate_base + st.missing_base + st.stale_base,
            uav.len()
        );
        if seed == 0 {
            println!(
                "{} UAV rows, {} base rows delayed/reordered: paired {}, duplicate {}, stale {}, missing {}",
                uav.len(),
                base.len(),
                st.paired,
                st.duplicate_base,
                st.stale_base,
                st.missing_base
            );
        }
    }
}

#[test]
fn duplicated_uav_rows_are_skipped_not_paired_twice() {
    let mut uav: Vec<TrackRow> = (0..100).map(|k| row(k, 17, 100.0 + truth(17, k))).collect();
    let base: Vec<TrackRow> = (0..100).map(|k| row(k, 17, 100.0)).collect();
    uav.push(uav[40]);
    uav.push(uav[41]);
    let (pairs, st) = pair(&uav, &base);
    assert_eq!(st.duplicate_uav, 4, "{st:?}");
    assert_eq!(pairs.len(), 98);
    assert!(pairs.iter().all(|p| p.sfn != 40 && p.sfn != 41));
}
