//! Synthesis speed: 100 PRB at 30.72 Msps, 2 cells with 3 taps each, CFO and white noise, one core.
//! Target >= 30.72 Msamples/s (real time at 20 MHz). Run: `cargo bench --bench synth`; criterion
//! prints the throughput in elements (samples) per second. The group `awgn` measures the white noise alone
//! (receiver::synth::Awgn) beside the ziggurat it replaced (rand_distr's StandardNormal, two per sample).

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use num_complex::Complex32;
use rand::{Rng, SeedableRng};
use receiver::iq::{encode, Datatype};
use receiver::synth::config::OutputDatatype;
use receiver::synth::{build, lte_source, Awgn, CellSpec, SynthConfig, TapSpec};

fn config() -> SynthConfig {
    let taps = |s: f64| {
        vec![
            TapSpec {
                delay_ns: 120.0 * s,
                gain_db: -3.0,
                phase_deg: 40.0,
            },
            TapSpec {
                delay_ns: 450.0 * s,
                gain_db: -8.0,
                phase_deg: -120.0,
            },
            TapSpec {
                delay_ns: 900.0 * s,
                gain_db: -14.0,
                phase_deg: 10.0,
            },
        ]
    };
    SynthConfig {
        sample_rate: Some(30.72e6),
        // Long enough that the benchmark never reaches the end.
        duration_ms: 3_600_000.0,
        snr_db: Some(10.0),
        seed: 1,
        center_frequency: Some(1.955e9),
        datetime: None,
        start_offset: 0,
        datatype: OutputDatatype::Ci16,
        carrier_phase: false,
        cells: vec![
            CellSpec {
                ports: 2,
                cfo: 1500.0,
                taps: taps(1.0),
                ..CellSpec::new(17, 100)
            },
            CellSpec {
                power_db: -3.0,
                delay: 1234.5,
                cfo: -800.0,
                taps: taps(1.7),
                ..CellSpec::new(250, 100)
            },
        ],
    }
}

/// One frame (10 subframes) per iteration.
const BLOCKS: usize = 10;

fn bench(c: &mut Criterion) {
    let cfg = config();
    let mut g = c.benchmark_group("synth_100prb_30p72msps_2cells_3taps");
    g.throughput(Throughput::Elements((BLOCKS * 30_720) as u64));
    g.sample_size(20);
    let mut built = build(&cfg, "bench", &mut |s, seed| lte_source(s, seed)).expect("builds");
    let mut block: Vec<Complex32> = Vec::new();
    g.bench_function("synthesis", |b| {
        b.iter(|| {
            for _ in 0..BLOCKS {
                let more = built.synth.next_block(&mut block).expect("synthesis");
                assert!(more);
            }
            block.len()
        })
    });
    let mut built = build(&cfg, "bench", &mut |s, seed| lte_source(s, seed)).expect("builds");
    let mut bytes = Vec::new();
    g.bench_function("synthesis_and_ci16_encoding", |b| {
        b.iter(|| {
            for _ in 0..BLOCKS {
                let more = built.synth.next_block(&mut block).expect("synthesis");
                assert!(more);
                bytes.clear();
                encode(Datatype::Ci16Le, &block, &mut bytes);
            }
            bytes.len()
        })
    });
    g.finish();
    bench_noise(c);
}

/// One 15 PRB capture subframe (3.84 Msps) per iteration, as the replay adds noise block by block.
const NOISE_BLOCK: usize = 3840;

fn bench_noise(c: &mut Criterion) {
    let mut g = c.benchmark_group("awgn");
    g.throughput(Throughput::Elements(NOISE_BLOCK as u64));
    let mut x = vec![Complex32::default(); NOISE_BLOCK];
    let mut awgn = Awgn::new(1.0, 1);
    g.bench_function("box_muller_lanes", |b| {
        b.iter(|| {
            awgn.add_to(&mut x);
            x[0]
        })
    });
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(1);
    g.bench_function("ziggurat_reference", |b| {
        b.iter(|| {
            for v in &mut x {
                let re: f32 = rng.sample(rand_distr::StandardNormal);
                let im: f32 = rng.sample(rand_distr::StandardNormal);
                v.re += re;
                v.im += im;
            }
            x[0]
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
