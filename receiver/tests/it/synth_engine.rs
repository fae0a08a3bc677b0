//! The synthesiser's signal: what a receiver demodulates from a synthesised capture must be the
//! configured grids, delays, offsets, taps and SNR.

use num_complex::{Complex32, Complex64};
use receiver::lte::{CellConfig, DownlinkGenerator, Numerology, OfdmDemodulator, ResourceGrid};
use receiver::synth::build::cell_seed;
use receiver::synth::config::OutputDatatype;
use receiver::synth::engine::capture_numerology;
use receiver::synth::{
    build, CellSpec, GridSource, RandomQpskSource, StaticChannel, SynthCell, SynthConfig,
    Synthesizer, TapSpec,
};

fn config(cells: Vec<CellSpec>) -> SynthConfig {
    SynthConfig {
        sample_rate: None,
        duration_ms: 20.0,
        snr_db: None,
        seed: 11,
        center_frequency: None,
        datetime: None,
        start_offset: 0,
        datatype: OutputDatatype::Cf32,
        carrier_phase: false,
        cells,
    }
}

fn qpsk(c: &CellSpec, seed: u64) -> receiver::Result<Box<dyn GridSource>> {
    Ok(Box::new(RandomQpskSource::new(
        Numerology::new(c.n_rb, c.cp)?,
        usize::from(c.ports),
        seed,
    )))
}

/// The LTE generator with no filler: every RE (PSS, SSS, CRS, PBCH) is a function of (PCI, SFN, subframe).
fn lte_no_filler(c: &CellSpec, seed: u64) -> receiver::Result<Box<dyn GridSource>> {
    let mut cfg = CellConfig::new(c.pci, c.n_rb);
    cfg.ports = c.ports;
    cfg.seed = seed;
    cfg.filler_load = 0.0;
    Ok(Box::new(DownlinkGenerator::new(&cfg)?))
}

fn collect(s: &mut Synthesizer) -> Vec<Complex32> {
    let mut all = Vec::new();
    let mut block = Vec::new();
    while s.next_block(&mut block).expect("synthesis") {
        all.extend_from_slice(&block);
    }
    all
}

/// Demodulates the capture subframe starting at sample `start` with the capture's FFT size.
fn demod(x: &[Complex32], start: usize, num: &Numerology, fft_cap: usize) -> ResourceGrid {
    let num_cap = capture_numerology(num, fft_cap);
    let mut d = OfdmDemodulator::new(&num_cap);
    let mut g = ResourceGrid::new(num);
    d.demodulate_subframe(&x[start..start + num_cap.samples_per_subframe()], &mut g);
    g
}

/// Sum over ports of each port's grid (unit port weights), as the synthesiser transmits them.
fn summed_grid(src: &mut dyn GridSource, sfn: u16, sf: u8) -> ResourceGrid {
    let num = src.numerology().clone();
    let mut grids: Vec<ResourceGrid> = (0..src.ports()).map(|_| ResourceGrid::new(&num)).collect();
    src.subframe(sfn, sf, &mut grids);
    let mut sum = ResourceGrid::new(&num);
    for g in &grids {
        for l in 0..g.n_sym() {
            for k in 0..g.n_sc() {
                sum.add(k, l, g.get(k, l));
            }
        }
    }
    sum
}

/// Normalised complex correlation and complex gain of `y` against the reference `x`.
fn corr_gain(x: &ResourceGrid, y: &ResourceGrid) -> (f64, Complex64) {
    let (mut xy, mut xx, mut yy) = (Complex64::default(), 0.0, 0.0);
    for l in 0..x.n_sym() {
        for k in 0..x.n_sc() {
            let a = x.get(k, l);
            let b = y.get(k, l);
            let (a, b) = (
                Complex64::new(f64::from(a.re), f64::from(a.im)),
                Complex64::new(f64::from(b.re), f64::from(b.im)),
            );
            xy += a.conj() * b;
            xx += a.norm_sqr();
            yy += b.norm_sqr();
        }
    }
    (xy.norm() / (xx * yy).sqrt(), xy / xx)
}

#[test]
fn clean_capture_demodulated_at_truth_timing_equals_the_generator_grids() {
    // (cell, capture rate, start offset): standard rate; an offset start; a 25 PRB cell at 15.36 Msps.
    let cases = [
        (
            CellSpec {
                sfn: 5,
                ports: 2,
                ..CellSpec::new(301, 15)
            },
            None,
            0u64,
        ),
        (
            CellSpec {
                sfn: 1023,
                ..CellSpec::new(0, 6)
            },
            None,
            3000,
        ),
        (
            CellSpec {
                delay: 37.0,
                ..CellSpec::new(123, 25)
            },
            Some(15.36e6),
            1000,
        ),
    ];
    for (cell, rate, offset) in cases {
        let mut cfg = config(vec![cell.clone()]);
        cfg.sample_rate = rate;
        cfg.start_offset = offset;
        cfg.duration_ms = 25.0;
        let mut b = build(&cfg, "t", &mut lte_no_filler).expect("builds");
        let x = collect(&mut b.synth);
        assert_eq!(x.len() as u64, b.truth.samples);
        let tc = &b.truth.cells[0];
        let fs = b.truth.sample_rate;
        let fft_cap = (fs / 15e3).round() as usize;
        let start = tc.frame_start_sample as usize;
        assert_eq!(start as f64, tc.frame_start_sample, "integer delay");
        let num = Numerology::new(cell.n_rb, cell.cp).expect("standard");
        let mut reference = lte_no_filler(&cell, cell_seed(cfg.seed, cell.pci)).expect("source");
        // Subframes 0 and 5 carry PSS/SSS (and 0 the PBCH): the timing and SFN must be the truth's.
        for sf in [0u8, 1, 5] {
            let at = start + usize::from(sf) * fft_cap * 15;
            let y = demod(&x, at, &num, fft_cap);
            let want = summed_grid(reference.as_mut(), tc.sfn_at_frame_start, sf);
            let (corr, gain) = corr_gain(&want, &y);
            assert!(corr > 0.999, "PCI {} subframe {sf}: corr {corr}", cell.pci);
            assert!(
                (gain - Complex64::new(1.0, 0.0)).norm() < 1e-3,
                "PCI {} gain {gain}",
                cell.pci
            );
        }
    }
}

#[test]
fn offset_start_puts_the_frame_start_where_the_shared_vectors_do() {
    // As srsran_pci0_n6_snr0: 1.92 Msps cut 3000 samples into frame 0 -> frame start 16200, SFN 1.
    let mut cfg = config(vec![CellSpec::new(0, 6)]);
    cfg.start_offset = 3000;
    let b = build(&cfg, "t", &mut qpsk).expect("builds");
    assert_eq!(b.truth.cells[0].frame_start_sample, 16200.0);
    assert_eq!(b.truth.cells[0].sfn_at_frame_start, 1);
}

#[test]
fn quarter_sample_delay_shows_as_the_right_phase_ramp() {
    let cell = CellSpec {
        delay: 10.25,
        ..CellSpec::new(17, 25)
    };
    let cfg = config(vec![cell.clone()]);
    let mut b = build(&cfg, "t", &mut qpsk).expect("builds");
    assert_eq!(b.truth.cells[0].frame_start_sample, 10.25);
    let x = collect(&mut b.synth);
    let num = Numerology::new(25, cell.cp).expect("standard");
    let y = demod(&x, 10, &num, 512);
    let mut src = qpsk(&cell, cell_seed(cfg.seed, 17)).expect("source");
    let want = summed_grid(src.as_mut(), 0, 0);
    let mut worst = 0.0f64;
    for l in 0..num.symbols_per_subframe() {
        for k in 0..num.n_sc() {
            let h = y.get(k, l) / want.get(k, l);
            let expected =
                -std::f64::consts::TAU * num.subcarrier_freq_index(k) as f64 * 0.25 / 512.0;
            let err = (f64::from(h.arg()) - expected).abs();
            worst = worst.max(err);
            assert!(
                (f64::from(h.norm()) - 1.0).abs() < 1e-3,
                "|H| {} at k {k}",
                h.norm()
            );
        }
    }
    // The ramp spans +-0.46 rad across the band; the synthesis must follow it to 1 mrad.
    assert!(worst < 1e-3, "phase error {worst} rad");
}

#[test]
fn cfo_measured_by_cp_correlation_equals_the_configured_value() {
    for cfo in [1500.0, -7321.5] {
        let cell = CellSpec {
            cfo,
            ..CellSpec::new(77, 6)
        };
        let mut b =
            build(&config(vec![cell]), "t", &mut receiver::synth::lte_source).expect("builds");
        let x = collect(&mut b.synth);
        let num = Numerology::new(6, receiver::lte::CyclicPrefix::Normal).expect("standard");
        let (n, s) = (num.fft_size, num.samples_per_subframe());
        let mut acc = Complex64::default();
        for sf in 0..x.len() / s {
            for l in 0..num.symbols_per_subframe() {
                let st = sf * s + num.symbol_start(l);
                for i in 0..num.cp_len(l % 7) {
                    let (a, c) = (x[st + i], x[st + i + n]);
                    acc += Complex64::new(f64::from(a.re), -f64::from(a.im))
                        * Complex64::new(f64::from(c.re), f64::from(c.im));
                }
            }
        }
        let est = acc.arg() / std::f64::consts::TAU * 1.92e6 / n as f64;
        assert!(
            (est - cfo).abs() < 1.0,
            "configured {cfo} Hz, measured {est} Hz"
        );
    }
}

#[test]
fn measured_per_re_snr_equals_the_configured_one_within_0p3_db() {
    // Two cells (the weaker at -6 dB) in a capture at twice the widest cell's rate: the SNR is the
    // strongest cell's, per subcarrier of the same (capture-size) FFT.
    let strong = CellSpec {
        ports: 2,
        ..CellSpec::new(17, 25)
    };
    let weak = CellSpec {
        power_db: -6.0,
        delay: 100.0,
        ..CellSpec::new(250, 25)
    };
    for snr in [-5.0, 3.0, 20.0] {
        let mut cfg = config(vec![weak.clone(), strong.clone()]);
        cfg.sample_rate = Some(15.36e6);
        cfg.snr_db = Some(snr);
        let mut noisy = build(&cfg, "t", &mut receiver::synth::lte_source).expect("builds");
        cfg.snr_db = None;
        let mut clean_cfg = cfg.clone();
        clean_cfg.cells = vec![strong.clone()];
        let mut clean = build(&clean_cfg, "t", &mut receiver::synth::lte_source).expect("builds");
        let mut both_clean = build(&cfg, "t", &mut receiver::synth::lte_source).expect("builds");
        let xn = collect(&mut noisy.synth);
        let xs = collect(&mut clean.synth);
        let xb = collect(&mut both_clean.synth);
        let noise: Vec<Complex32> = xn.iter().zip(&xb).map(|(a, b)| a - b).collect();
        let num = Numerology::new(25, receiver::lte::CyclicPrefix::Normal).expect("standard");
        let (mut ps, mut pn, mut cnt) = (0.0f64, 0.0f64, 0u64);
        for sf in 0..19 {
            let at = sf * 15360;
            let gs = demod(&xs, at, &num, 1024);
            let gn = demod(&noise, at, &num, 1024);
            for l in 0..gs.n_sym() {
                for k in 0..gs.n_sc() {
                    ps += f64::from(gs.get(k, l).norm_sqr());
                    pn += f64::from(gn.get(k, l).norm_sqr());
                    cnt += 1;
                }
            }
        }
        let measured = 10.0 * (ps / pn).log10();
        assert!(cnt > 0);
        assert!(
            (measured - snr).abs() < 0.3,
            "configured {snr} dB, measured {measured} dB"
        );
    }
}

#[test]
fn configured_taps_give_the_configured_channel_response() {
    let taps = vec![
        TapSpec {
            delay_ns: 300.0,
            gain_db: -6.0,
            phase_deg: 90.0,
        },
        TapSpec {
            delay_ns: 1500.0,
            gain_db: -10.0,
            phase_deg: -30.0,
        },
    ];
    let cell = CellSpec {
        taps: taps.clone(),
        delay: 3.4,
        ..CellSpec::new(42, 25)
    };
    let cfg = config(vec![cell.clone()]);
    let mut b = build(&cfg, "t", &mut qpsk).expect("builds");
    let x = collect(&mut b.synth);
    let num = Numerology::new(25, cell.cp).expect("standard");
    // Demodulate at the bulk path's integer timing: the 0.4-sample rest is part of every path's ramp.
    let y = demod(&x, 3 + 7680, &num, 512);
    let mut src = qpsk(&cell, cell_seed(cfg.seed, 42)).expect("source");
    let want = summed_grid(src.as_mut(), 0, 1);
    let fs = 7.68e6;
    let mut worst = 0.0f64;
    for k in 0..num.n_sc() {
        let f = num.subcarrier_freq_index(k) as f64 * 15e3;
        let mut h = Complex64::from_polar(1.0, -std::f64::consts::TAU * f * 0.4 / fs);
        for t in &taps {
            let tau = 0.4 / fs + t.delay_ns * 1e-9;
            h += Complex64::from_polar(10f64.powf(t.gain_db / 20.0), t.phase_deg.to_radians())
                * Complex64::from_polar(1.0, -std::f64::consts::TAU * f * tau);
        }
        let mut est = Complex64::default();
        for l in 0..num.symbols_per_subframe() {
            let r = y.get(k, l) / want.get(k, l);
            est += Complex64::new(f64::from(r.re), f64::from(r.im));
        }
        est /= num.symbols_per_subframe() as f64;
        worst = worst.max((est - h).norm());
    }
    assert!(worst < 1e-3, "channel response error {worst}");
}

#[test]
fn a_tap_beyond_the_cyclic_prefix_is_a_true_delayed_copy() {
    // 20 us at 7.68 Msps = 153.6 samples, four times the CP: synthesised with its own placement, the
    // capture must equal the sum of the direct cell and a separately delayed, scaled copy of it.
    let num = Numerology::new(25, receiver::lte::CyclicPrefix::Normal).expect("standard");
    let fs = 7.68e6;
    let g = Complex64::from_polar(0.5, 0.7);
    let cell = |ch: StaticChannel, amp: f32, w: Complex32| SynthCell {
        source: Box::new(RandomQpskSource::new(num.clone(), 1, 5)),
        channel: Box::new(ch),
        amplitude: amp,
        port_weights: vec![w],
        rotation_hz: 800.0,
        sfn: 3,
    };
    let total = 76_800;
    let with_tap = StaticChannel {
        taps: vec![(20e-6, g)],
        ..StaticChannel::los(2.0 / fs)
    };
    let mut a = Synthesizer::new(
        fs,
        512,
        0,
        total,
        vec![cell(with_tap, 1.0, Complex32::new(1.0, 0.0))],
        None,
    )
    .expect("engine");
    let gw = Complex32::new(g.re as f32, g.im as f32);
    let mut b = Synthesizer::new(
        fs,
        512,
        0,
        total,
        vec![
            cell(StaticChannel::los(2.0 / fs), 1.0, Complex32::new(1.0, 0.0)),
            cell(StaticChannel::los(2.0 / fs + 20e-6), 1.0, gw),
        ],
        None,
    )
    .expect("engine");
    let (xa, xb) = (collect(&mut a), collect(&mut b));
    let worst = xa
        .iter()
        .zip(&xb)
        .map(|(p, q)| (p - q).norm())
        .fold(0.0f32, f32::max);
    let rms = (xa.iter().map(|v| v.norm_sqr()).sum::<f32>() / xa.len() as f32).sqrt();
    assert!(
        rms > 0.01 && worst < 1e-4 * rms,
        "max difference {worst} (rms {rms})"
    );
}

#[test]
fn doppler_drifts_the_delay_and_the_truth_follows() {
    // 2 kHz of Doppler at 100 MHz: every path's delay shrinks at 2e-5 s/s, 3.07 samples in 20 ms here.
    let fs = 7.68e6;
    let rate = -2000.0 / 1e8;
    // A receiver offset of -2 kHz cancels the carrier part, so no inter-carrier leakage blurs the
    // delay estimate: what remains is the code Doppler alone.
    let cell = CellSpec {
        doppler: 2000.0,
        cfo: -2000.0,
        delay: 40.0,
        ..CellSpec::new(5, 25)
    };
    let mut cfg = config(vec![cell.clone()]);
    cfg.center_frequency = Some(1e8);
    cfg.start_offset = 1;
    let mut b = build(&cfg, "t", &mut qpsk).expect("builds");
    // The first frame is sent at capture index -1 and arrives 40 samples (plus 2e-5 of drift) later.
    let tc = &b.truth.cells[0];
    let want = -1.0 + 40.0 + rate * (-1.0 / fs) * fs;
    assert!(
        (tc.frame_start_sample - want).abs() < 1e-6,
        "{} vs {want}",
        tc.frame_start_sample
    );
    let x = collect(&mut b.synth);
    let num = Numerology::new(25, cell.cp).expect("standard");
    let mut src = qpsk(&cell, cell_seed(cfg.seed, 5)).expect("source");
    for j in [1i64, 18] {
        // Transmit subframe j (capture index 7680 j - 1) is received ~40 + rate * t samples later.
        let tx = 7680 * j - 1;
        // The estimate averages the subframe's 14 symbols: the delay at their mean start (3567 samples in).
        let d = 40.0 + rate * (tx + 3567) as f64;
        let at = (tx as f64 + d).floor() as usize;
        let y = demod(&x, at, &num, 512);
        let sfn = (i64::from(cell.sfn) + j.div_euclid(10)) as u16;
        let g = summed_grid(src.as_mut(), sfn, (j % 10) as u8);
        let mut acc = Complex64::default();
        for l in 0..num.symbols_per_subframe() {
            for k in 0..num.n_sc() - 1 {
                if num.subcarrier_freq_index(k) + 1 != num.subcarrier_freq_index(k + 1) {
                    continue;
                }
                let h0 = y.get(k, l) / g.get(k, l);
                let h1 = y.get(k + 1, l) / g.get(k + 1, l);
                let r = h1 * h0.conj();
                acc += Complex64::new(f64::from(r.re), f64::from(r.im));
            }
        }
        let measured = at as f64 - acc.arg() * 512.0 / std::f64::consts::TAU - tx as f64;
        assert!(
            (measured - d).abs() < 0.005,
            "subframe {j}: delay {measured} samples, want {d}"
        );
    }
}
