//! LTE PHY signal speed: the Gold generator (bits/s), the per-cell CRS table, one generated subframe
//! (100 PRB, 2 ports, full filler: REs/s) and a blind PBCH decode (1/2/4 ports x 4 segments).
//! Run: `cargo bench --bench lte_signals`; criterion prints time per call and throughput.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use num_complex::Complex32;
use receiver::lte::crs::CrsTable;
use receiver::lte::gold::Gold;
use receiver::lte::pbch::{PbchDecoder, PbchEncoder};
use receiver::lte::{CellConfig, CyclicPrefix, DownlinkGenerator, Numerology, ResourceGrid};
use std::hint::black_box;

fn gold(c: &mut Criterion) {
    let mut g = c.benchmark_group("gold");
    let mut buf = vec![0u8; 1 << 16];
    g.throughput(Throughput::Elements(buf.len() as u64));
    g.bench_function("fill_64k_bits", |b| {
        b.iter(|| Gold::new(black_box(0x1234_5678)).fill_bits(&mut buf))
    });
    g.finish();
}

fn crs(c: &mut Criterion) {
    let num = Numerology::new(100, CyclicPrefix::Normal).expect("standard");
    c.bench_function("crs_table_100prb_all_20_slots", |b| {
        b.iter(|| CrsTable::new(black_box(301), &num))
    });
}

fn generator(c: &mut Criterion) {
    let cfg = CellConfig {
        ports: 2,
        ..CellConfig::new(301, 100)
    };
    let mut gen = DownlinkGenerator::new(&cfg).expect("valid");
    let mut grids = vec![ResourceGrid::new(gen.numerology()); 2];
    let mut g = c.benchmark_group("downlink");
    g.throughput(Throughput::Elements((1200 * 14 * 10) as u64));
    g.bench_function("frame_100prb_2ports", |b| {
        b.iter(|| {
            for sf in 0..10 {
                gen.subframe(black_box(5), sf, &mut grids);
            }
        })
    });
    let mut bare = DownlinkGenerator::new(&CellConfig {
        filler_load: 0.0,
        ..cfg
    })
    .expect("valid");
    g.bench_function("frame_100prb_2ports_no_filler", |b| {
        b.iter(|| {
            for sf in 0..10 {
                bare.subframe(black_box(5), sf, &mut grids);
            }
        })
    });
    g.finish();
}

fn pbch_decode(c: &mut Criterion) {
    let num = Numerology::central_6rb(CyclicPrefix::Normal);
    let mut enc = PbchEncoder::new(&num, 150, 4);
    let dec = PbchDecoder::new(&num, 150);
    let mib = receiver::lte::Mib {
        n_rb: 50,
        phich_duration: receiver::lte::PhichDuration::Normal,
        phich_resource: receiver::lte::PhichResource::One,
        sfn: 31,
    };
    let y: Vec<Complex32> = {
        let p = enc.frame_symbols(&mib);
        (0..p[0].len())
            .map(|i| p.iter().map(|x| x[i]).sum())
            .collect()
    };
    let h: Vec<Vec<Complex32>> = (0..4)
        .map(|_| vec![Complex32::new(1.0, 0.0); y.len()])
        .collect();
    // Worst case for a blind decoder: a 4-port cell is found last (after 4 + 4 failed tries).
    c.bench_function("pbch_blind_decode_4ports", |b| {
        b.iter(|| dec.decode(black_box(&y), &h, 0.1))
    });
}

criterion_group!(benches, gold, crs, generator, pbch_decode);
criterion_main!(benches);
