//! Survey speed (issue 23 item 4): CPU time of `Surveyor::process` on a 30.72 Msps capture holding
//! three carriers (25, 15 and 6 PRB on band-3 raster points, one common 3 ppm oscillator error, made
//! by the project's generator), one thread, against the capture's duration (faster than real time
//! means a ratio above 1).
//! Run: `cargo bench --bench survey_speed` (CELLNAV_RUNS=7 by default, CELLNAV_MS=40,80 the
//! durations, CELLNAV_SPEED_SNR the 25 PRB carrier's per-RE SNR, default 10 dB, CELLNAV_LOG=<filter>
//! the log). CPU time: the thread's own clock (`clock_gettime(CLOCK_THREAD_CPUTIME_ID)`).

use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use receiver::dsp::rotate::rotate_in_place;
use receiver::survey::{SurveyConfig, Surveyor, Wideband};
use receiver::synth::{generate, CellSpec, SynthConfig};
use receiver::Complex32;
use std::time::Instant;

const FS: f64 = 30.72e6;
const CENTRE_HZ: f64 = 1842.5e6;
const PPM: f64 = 3.0;
/// (PCI, N_RB, carrier centre Hz, power dB).
const CARRIERS: [(u16, u16, f64, f64); 3] = [
    (123, 25, 1835.0e6, 0.0),
    (301, 15, 1846.3e6, -3.0),
    (7, 6, 1851.7e6, -3.0),
];

#[path = "thread_clock.rs"]
mod thread_clock;
use thread_clock::thread_cpu_ns;

/// The three carriers, each generated alone at 30.72 Msps without noise, shifted to its place plus
/// f_c x PPM, summed, with white noise `snr_db` under the 25 PRB carrier per subcarrier.
fn capture(ms: f64, snr_db: f64) -> Vec<Complex32> {
    let mut sum: Vec<Complex32> = Vec::new();
    for (i, &(pci, n_rb, f_c, power_db)) in CARRIERS.iter().enumerate() {
        let mut cell = CellSpec::new(pci, n_rb);
        cell.sfn = 100 + i as u16;
        let cfg = SynthConfig {
            sample_rate: Some(FS),
            duration_ms: ms,
            snr_db: None,
            seed: 3 + i as u64,
            center_frequency: Some(f_c),
            datetime: None,
            start_offset: 1_000 * i as u64,
            datatype: Default::default(),
            carrier_phase: false,
            cells: vec![cell],
        };
        let (mut x, _) = match generate(&cfg, "survey_speed") {
            Ok(v) => v,
            Err(e) => panic!("synthesis failed: {e}"),
        };
        let p = x.iter().map(|v| f64::from(v.norm_sqr())).sum::<f64>() / x.len() as f64;
        let g = (10f64.powf(power_db / 10.0) / p).sqrt() as f32;
        rotate_in_place(&mut x, f_c - CENTRE_HZ + f_c * PPM * 1e-6, FS, 0.0);
        if sum.is_empty() {
            sum = vec![Complex32::default(); x.len()];
        }
        for (s, v) in sum.iter_mut().zip(&x) {
            *s += v * g;
        }
    }
    let sd = (2048.0 / 300.0 / 10f64.powf(snr_db / 10.0) / 2.0).sqrt() as f32;
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(1);
    for s in &mut sum {
        *s += Complex32::new(
            rng.sample::<f32, _>(StandardNormal) * sd,
            rng.sample::<f32, _>(StandardNormal) * sd,
        );
    }
    sum
}

fn main() {
    let runs: usize = std::env::var("CELLNAV_RUNS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(7)
        .max(1);
    if let Ok(filter) = tracing_subscriber::EnvFilter::try_from_env("CELLNAV_LOG") {
        tracing_subscriber::fmt().with_env_filter(filter).init();
    }
    let durations: Vec<f64> = std::env::var("CELLNAV_MS")
        .unwrap_or_else(|_| "40,80".into())
        .split(',')
        .filter_map(|s| s.trim().parse().ok())
        .collect();
    let snr_db: f64 = std::env::var("CELLNAV_SPEED_SNR")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(10.0);
    println!(
        "survey speed: 30.72 Msps, 3 carriers (25/15/6 PRB), 25 PRB carrier at {snr_db} dB per RE, \
         {runs} runs each, one thread"
    );
    for ms in durations {
        let x = capture(ms, snr_db);
        let cfg = SurveyConfig {
            acquire: receiver::acquire::AcquireConfig {
                max_window_ms: ms,
                ..SurveyConfig::default().acquire
            },
            ..SurveyConfig::default()
        };
        let mut cpu = Vec::with_capacity(runs);
        let mut found = (0, 0);
        for _ in 0..runs {
            let mut s = match Surveyor::new(&cfg) {
                Ok(s) => s,
                Err(e) => panic!("config: {e}"),
            };
            let c0 = thread_cpu_ns();
            let t0 = Instant::now();
            let r = s.process(Wideband {
                samples: &x,
                sample_rate: FS,
                center_frequency_hz: CENTRE_HZ,
            });
            let w = t0.elapsed().as_secs_f64() * 1e3;
            cpu.push(match (c0, thread_cpu_ns()) {
                (Some(a), Some(b)) => (b - a) as f64 * 1e-6,
                _ => w,
            });
            if let Ok(r) = r {
                let right = CARRIERS
                    .iter()
                    .filter(|&&(pci, n_rb, f_c, _)| {
                        r.cells
                            .iter()
                            .any(|c| c.pci == pci && c.n_rb == Some(n_rb) && c.frequency_hz == f_c)
                    })
                    .count();
                found = (right, r.cells.len());
            }
        }
        cpu.sort_by(f64::total_cmp);
        let med = cpu[cpu.len() / 2];
        println!(
            "{ms:5.0} ms capture: cpu median {med:8.2} ms  min {:8.2} ms  {:5.2}x real time  \
             carriers right {}/3, cells reported {}",
            cpu[0],
            ms / med,
            found.0,
            found.1
        );
    }
}
