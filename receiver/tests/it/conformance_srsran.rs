//! Conformance of cellnav's LTE downlink signals with srsRAN 4G, an implementation we did not write: at the
//! truth timing of every srsRAN-generated capture, the PSS, SSS, CRS and PBCH REs cellnav generates for the
//! same cell match the received ones, and cellnav's PBCH decoder reads srsRAN's MIB (and a real capture's).
//!
//! Figure of merit per signal and subframe: rho = |<rx, ref>| / (|rx| |ref|) over that signal's REs.
//! Clean captures must reach rho >= 0.99. Noisy ones cannot: with per-RE SINR s the expected value is
//! sqrt(s / (1 + s)) (0.953 at 10 dB). There, s is derived per signal and subframe from the capture itself:
//! the noise power per RE N0 is measured on the FFT bins outside the occupied band (white noise fills
//! them, the LTE signal does not), interference from a second cell is 10^(rel_dB/10) times the strong
//! cell's RE power, and s = (P_rx - N0 - I) / (N0 + I). Each subframe must reach
//! sqrt(s/(1+s)) - 4 sigma, and the mean over all subframes of a signal its mean bound minus 4 sigma of
//! the mean minus SYSTEMATIC_MARGIN. sigma: with rx = a ref + n over N REs and s estimated from the same
//! REs, rho^2 - s/(1+s) ~ -w/(1+s) to first order, w the relative deviation of the noise energy
//! (sd 1/sqrt(N)); so sigma = (1 - rho^2) / (2 rho sqrt(N)). 4 sigma: a correct implementation fails about
//! once in 30 000 subframes. A wrong sequence gives rho ~ 1/sqrt(N), below every bound used here.

use crate::common;

use num_complex::Complex32;
use receiver::iq::read_capture;
use receiver::lte::chest::estimate_at;
use receiver::lte::crs::CrsTable;
use receiver::lte::pbch::{pbch_res, PbchDecoded, PbchDecoder};
use receiver::lte::pss::{pss_sequence, pss_symbol_in_slot, sync_subcarrier, SYNC_LEN};
use receiver::lte::sss::{sss_sequence, sss_symbol_in_slot};
use receiver::lte::{
    CellConfig, CyclicPrefix, DownlinkGenerator, Numerology, OfdmDemodulator, OfdmModulator,
    PhichDuration, PhichResource, ResourceGrid,
};
use serde_json::Value;

/// Required rho on the clean captures (the acceptance figure).
const CLEAN_MIN_RHO: f32 = 0.99;
/// Spread multiplier of the per-subframe bound (see the module docs).
const SIGMA_MULT: f32 = 4.0;
/// Systematic error of the expected rho, beyond its statistical spread: N0 is measured over ~10^3-10^4
/// guard bins (a few % of N0) and a second cell's interference is modelled as a fully loaded carrier.
const SYSTEMATIC_MARGIN: f32 = 0.01;
/// Amplitude of port 1 relative to port 0 in the 2-port capture (vectors README: port0 + 0.8 e^{j1.1} port1).
const PORT1_GAIN: f32 = 0.8;
const PORT1_PHASE: f32 = 1.1;
/// Pilots averaged each side by the PBCH channel estimate: the srsRAN files have a flat channel.
const CHEST_HALF_WINDOW: usize = 6;
/// The real capture's channel is frequency selective: a narrower estimate.
const CHEST_HALF_WINDOW_REAL: usize = 1;

/// A cell's truth from `NAME.truth.json`.
#[derive(Debug, Clone)]
struct CellTruth {
    pci: u16,
    ports: u8,
    n_rb: u16,
    rel_power_db: f32,
    frame_start: f64,
    sfn: u16,
}

struct Capture {
    cfo_hz: f64,
    x: Vec<Complex32>,
    cells: Vec<CellTruth>,
    clean: bool,
}

fn load(shared: &std::path::Path, name: &str) -> Capture {
    let dir = shared.join("vectors").join("lte");
    let truth: Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join(format!("{name}.truth.json"))).expect("truth json"),
    )
    .expect("truth parses");
    let (info, mut x) =
        read_capture(&dir.join(format!("{name}.sigmf-meta"))).expect("capture reads");
    let cfo_hz = truth["cfo_hz"].as_f64().expect("cfo_hz");
    let fs = info.sample_rate;
    // Remove the applied frequency offset (a constant phase is irrelevant to |rho|).
    if cfo_hz != 0.0 {
        for (n, v) in x.iter_mut().enumerate() {
            let ph = -2.0 * std::f64::consts::PI * cfo_hz * n as f64 / fs;
            *v *= Complex32::new(ph.cos() as f32, ph.sin() as f32);
        }
    }
    let cells = truth["cells"]
        .as_array()
        .expect("cells")
        .iter()
        .map(|c| CellTruth {
            pci: c["pci"].as_u64().expect("pci") as u16,
            ports: c["ports"].as_u64().expect("ports") as u8,
            n_rb: c["n_rb"].as_u64().expect("n_rb") as u16,
            rel_power_db: c["rel_power_db"].as_f64().expect("rel") as f32,
            frame_start: c["frame_start_sample"].as_f64().expect("frame_start"),
            sfn: c["sfn_at_frame_start"].as_u64().expect("sfn") as u16,
        })
        .collect();
    Capture {
        cfo_hz,
        x,
        cells,
        clean: truth["snr_re_db"].is_null(),
    }
}

fn rho(rx: &[Complex32], rf: &[Complex32]) -> f32 {
    let dot: Complex32 = rx.iter().zip(rf).map(|(a, b)| a * b.conj()).sum();
    let ea: f32 = rx.iter().map(|a| a.norm_sqr()).sum();
    let eb: f32 = rf.iter().map(|b| b.norm_sqr()).sum();
    dot.norm() / (ea * eb).sqrt().max(1e-30)
}

/// A numerology that demodulates more bins than the carrier occupies, so the outer ones (noise only)
/// measure N0. Same FFT size and CP, hence the same symbol timing.
fn wide(num: &Numerology) -> Numerology {
    Numerology {
        n_rb: ((num.fft_size - 2) / 12) as u16,
        cp: num.cp,
        fft_size: num.fft_size,
    }
}

/// One demodulated subframe: the occupied grid and the noise power per RE from the guard bins.
struct RxSubframe {
    grid: ResourceGrid,
    n0: f32,
}

/// Demodulates the subframe whose first sample is at the (fractional) index `start`: FFT windows at the
/// integer part, the fraction removed as a phase ramp across subcarriers.
fn demodulate(x: &[Complex32], num: &Numerology, start: f64) -> Option<RxSubframe> {
    let w = wide(num);
    let n0i = start.floor();
    let frac = start - n0i;
    let s = n0i as usize;
    if s + num.samples_per_subframe() > x.len() {
        return None;
    }
    let mut d = OfdmDemodulator::new(&w);
    let mut gw = ResourceGrid::new(&w);
    d.demodulate_subframe(&x[s..s + num.samples_per_subframe()], &mut gw);
    let off = (w.n_sc() - num.n_sc()) / 2;
    let mut grid = ResourceGrid::new(num);
    let mut noise = 0.0f64;
    let mut count = 0usize;
    for l in 0..grid.n_sym() {
        for kw in 0..w.n_sc() {
            let v = gw.get(kw, l);
            if kw < off || kw >= off + num.n_sc() {
                noise += f64::from(v.norm_sqr());
                count += 1;
            } else {
                let k = kw - off;
                // A signal delayed by `frac` samples turns by -2 pi f frac / N on subcarrier f: undo it.
                let f = num.subcarrier_freq_index(k) as f64;
                let ph = 2.0 * std::f64::consts::PI * f * frac / num.fft_size as f64;
                grid.set(k, l, v * Complex32::new(ph.cos() as f32, ph.sin() as f32));
            }
        }
    }
    Some(RxSubframe {
        grid,
        n0: (noise / count.max(1) as f64) as f32,
    })
}

/// rho of one signal in one subframe, with its bound.
#[derive(Debug, Clone)]
struct Measure {
    signal: String,
    sfn: u16,
    sf: u8,
    rho: f32,
    bound: f32,
    expected: f32,
    sigma: f32,
}

/// Expected rho and its spread for received REs `rx` given noise + interference power `ni` per RE.
fn expected_rho(rx: &[Complex32], ni: f32) -> (f32, f32) {
    let n = rx.len() as f32;
    let p: f32 = rx.iter().map(|v| v.norm_sqr()).sum::<f32>() / n;
    let s = ((p - ni) / ni.max(1e-30)).max(1e-6);
    let r = (s / (1.0 + s)).sqrt();
    (r, (1.0 - r * r) / (2.0 * r * n.sqrt()))
}

/// Compares every subframe of every whole frame of `cell` in `cap` with cellnav's generator.
fn conformance(cap: &Capture, cell: &CellTruth, interference: f32) -> Vec<Measure> {
    let cfg = CellConfig {
        ports: cell.ports,
        filler_load: 0.0,
        phich_duration: PhichDuration::Normal,
        phich_resource: PhichResource::One,
        ..CellConfig::new(cell.pci, cell.n_rb)
    };
    let mut gen = DownlinkGenerator::new(&cfg).expect("valid cell");
    let num = gen.numerology().clone();
    let spf = num.samples_per_frame() as f64;
    let sps = num.samples_per_subframe() as f64;
    let weights: Vec<Complex32> = (0..cell.ports)
        .map(|p| {
            if p == 0 {
                Complex32::new(1.0, 0.0)
            } else {
                Complex32::from_polar(PORT1_GAIN, PORT1_PHASE)
            }
        })
        .collect();
    let mut out = Vec::new();
    let mut grids = vec![ResourceGrid::new(&num); usize::from(cell.ports)];
    let first = -(cell.frame_start / spf).floor() as i64;
    for j in first.. {
        let f0 = cell.frame_start + j as f64 * spf;
        if f0 + spf > cap.x.len() as f64 {
            break;
        }
        let sfn = (i64::from(cell.sfn) + j).rem_euclid(1024) as u16;
        for sf in 0..10u8 {
            let Some(rx) = demodulate(&cap.x, &num, f0 + f64::from(sf) * sps) else {
                continue;
            };
            gen.subframe(sfn, sf, &mut grids);
            let ni = rx.n0 + interference;
            let mut push = |signal: String, res: &[(usize, usize)], rf: Vec<Complex32>| {
                let r: Vec<Complex32> = res.iter().map(|&(l, k)| rx.grid.get(k, l)).collect();
                let (expected, sigma, bound) = if cap.clean {
                    (1.0, 0.0, CLEAN_MIN_RHO)
                } else {
                    let (e, sg) = expected_rho(&r, ni);
                    (e, sg, e - SIGMA_MULT * sg)
                };
                out.push(Measure {
                    signal,
                    sfn,
                    sf,
                    rho: rho(&r, &rf),
                    bound,
                    expected,
                    sigma,
                });
            };
            if sf == 0 || sf == 5 {
                for (name, l) in [
                    ("PSS", pss_symbol_in_slot(num.cp)),
                    ("SSS", sss_symbol_in_slot(num.cp)),
                ] {
                    let res: Vec<_> = (0..SYNC_LEN)
                        .map(|n| (l, sync_subcarrier(&num, n)))
                        .collect();
                    let rf = res.iter().map(|&(l, k)| grids[0].get(k, l)).collect();
                    push(name.to_string(), &res, rf);
                }
            }
            for port in 0..cell.ports {
                let mut res = Vec::new();
                for l_sf in 0..num.symbols_per_subframe() {
                    if let Some(c) = gen.crs().in_subframe(port, usize::from(sf), l_sf) {
                        res.extend(c.iter().map(|(k, _)| (l_sf, k)));
                    }
                }
                let rf = res
                    .iter()
                    .map(|&(l, k)| grids[usize::from(port)].get(k, l))
                    .collect();
                push(format!("CRS{port}"), &res, rf);
            }
            if sf == 0 {
                let res = pbch_res(&num, cell.pci);
                let rf = res
                    .iter()
                    .map(|&(l, k)| {
                        grids
                            .iter()
                            .zip(&weights)
                            .map(|(g, w)| g.get(k, l) * w)
                            .sum()
                    })
                    .collect();
                push("PBCH".to_string(), &res, rf);
            }
        }
    }
    out
}

/// Asserts the measures of one capture and prints a summary per signal.
fn check(name: &str, ms: &[Measure]) {
    assert!(!ms.is_empty(), "{name}: nothing measured");
    let mut signals: Vec<&str> = ms.iter().map(|m| m.signal.as_str()).collect();
    signals.sort();
    signals.dedup();
    for s in signals {
        let v: Vec<&Measure> = ms.iter().filter(|m| m.signal == s).collect();
        let n = v.len() as f32;
        let mean = v.iter().map(|m| m.rho).sum::<f32>() / n;
        let mean_exp = v.iter().map(|m| m.expected).sum::<f32>() / n;
        let min = v.iter().map(|m| m.rho).fold(f32::INFINITY, f32::min);
        println!(
            "{name} {s:5}: {} subframes, rho min {min:.4} mean {mean:.4}, expected mean {mean_exp:.4}",
            v.len()
        );
        for m in &v {
            assert!(
                m.rho >= m.bound,
                "{name} {s} sfn {} sf {}: rho {:.4} < bound {:.4} (expected {:.4})",
                m.sfn,
                m.sf,
                m.rho,
                m.bound,
                m.expected
            );
        }
        if mean_exp < 1.0 {
            let sigma_mean = v.iter().map(|m| m.sigma * m.sigma).sum::<f32>().sqrt() / n;
            let floor = mean_exp - SIGMA_MULT * sigma_mean - SYSTEMATIC_MARGIN;
            assert!(
                mean >= floor,
                "{name} {s}: mean rho {mean:.4} < {floor:.4} (expected {mean_exp:.4}, sigma {sigma_mean:.4})"
            );
        }
    }
}

/// Mean power per occupied RE of the strongest cell, for the interference it causes another cell.
fn strong_cell_re_power(cap: &Capture, cell: &CellTruth, rel_other_db: f32) -> f32 {
    let num = Numerology::new(cell.n_rb, CyclicPrefix::Normal).expect("standard");
    let mut p = 0.0;
    let mut n = 0.0;
    let mut n0 = 0.0;
    let sps = num.samples_per_subframe() as f64;
    for sf in 1..5 {
        if let Some(rx) = demodulate(&cap.x, &num, cell.frame_start + sf as f64 * sps) {
            for l in 0..rx.grid.n_sym() {
                p += rx.grid.symbol(l).iter().map(|v| v.norm_sqr()).sum::<f32>();
                n += rx.grid.n_sc() as f32;
            }
            n0 += rx.n0 / 4.0;
        }
    }
    // Occupied power = P_strong (1 + 10^(rel/10)) + N0.
    (p / n - n0) / (1.0 + 10f32.powf(rel_other_db / 10.0))
}

#[test]
fn srsran_clean_captures_match_at_0p99() {
    let Some(shared) = common::shared() else {
        return;
    };
    for name in ["srsran_pci123_n25_clean", "srsran_pci333_n75_clean"] {
        let cap = load(&shared, name);
        assert!(cap.clean);
        let ms = conformance(&cap, &cap.cells[0], 0.0);
        check(name, &ms);
        // The test can fail: the CRS of a neighbouring PCI does not match.
        let mut wrong = cap.cells[0].clone();
        wrong.pci += 1;
        let bad = conformance(&cap, &wrong, 0.0);
        let crs_bad = bad
            .iter()
            .filter(|m| m.signal == "CRS0")
            .map(|m| m.rho)
            .fold(0.0, f32::max);
        assert!(crs_bad < 0.3, "{name}: CRS of pci+1 correlates {crs_bad}");
    }
}

#[test]
fn srsran_noisy_captures_match_at_their_snr_bound() {
    let Some(shared) = common::shared() else {
        return;
    };
    for name in [
        "srsran_pci0_n6_snr0",
        "srsran_pci301_n15_2ports",
        "srsran_pci77_n50_snrm5",
    ] {
        let cap = load(&shared, name);
        assert!(!cap.clean);
        println!("{name}: cfo removed {} Hz", cap.cfo_hz);
        let ms = conformance(&cap, &cap.cells[0], 0.0);
        check(name, &ms);
    }
}

/// Two cells: each is interference for the other, modelled as a fully loaded carrier at its relative
/// power. The model is conservative where srsRAN leaves REs empty (it schedules no PDSCH in the central
/// 6 PRBs of subframes 0 and 5): there the measured rho exceeds the expected one (e.g. cell 250's PSS).
#[test]
fn srsran_two_cells_match_at_their_sinr_bound() {
    let Some(shared) = common::shared() else {
        return;
    };
    let name = "srsran_twocell_n25";
    let cap = load(&shared, name);
    let strong = cap.cells[0].clone();
    let weak = cap.cells[1].clone();
    let p_strong = strong_cell_re_power(&cap, &strong, weak.rel_power_db);
    let p_weak = p_strong * 10f32.powf(weak.rel_power_db / 10.0);
    // Cell 17 sees cell 250 as interference and vice versa (both fully loaded).
    let ms17 = conformance(&cap, &strong, p_weak);
    check(&format!("{name} pci {}", strong.pci), &ms17);
    let ms250 = conformance(&cap, &weak, p_strong);
    check(
        &format!("{name} pci {} (fractional timing)", weak.pci),
        &ms250,
    );
}

/// Decodes the MIB of subframe 0 at `start` with channel estimates for up to 4 ports.
fn decode_mib(
    x: &[Complex32],
    num: &Numerology,
    pci: u16,
    start: f64,
    half_window: usize,
) -> Option<PbchDecoded> {
    let rx = demodulate(x, num, start)?;
    let crs = CrsTable::new(pci, num);
    let dec = PbchDecoder::new(num, pci);
    let y = dec.extract(&rx.grid);
    let h: Vec<Vec<Complex32>> = (0..4u8)
        .map(|p| estimate_at(&rx.grid, num, &crs, 0, p, dec.res(), half_window))
        .collect();
    dec.decode(&y, &h, rx.n0)
}

#[test]
fn srsran_mib_decodes_at_truth_timing() {
    let Some(shared) = common::shared() else {
        return;
    };
    for name in [
        "srsran_pci123_n25_clean",
        "srsran_pci333_n75_clean",
        "srsran_pci0_n6_snr0",
        "srsran_pci301_n15_2ports",
        "srsran_pci77_n50_snrm5",
        "srsran_twocell_n25",
    ] {
        let cap = load(&shared, name);
        let cell = &cap.cells[0];
        let num = Numerology::new(cell.n_rb, CyclicPrefix::Normal).expect("standard");
        let spf = num.samples_per_frame() as f64;
        let mut frames = 0;
        let mut decoded = 0;
        let mut j = -(cell.frame_start / spf).floor() as i64;
        loop {
            let f0 = cell.frame_start + j as f64 * spf;
            if f0 + num.samples_per_subframe() as f64 > cap.x.len() as f64 {
                break;
            }
            let sfn = (i64::from(cell.sfn) + j).rem_euclid(1024) as u16;
            frames += 1;
            if let Some(d) = decode_mib(&cap.x, &num, cell.pci, f0, CHEST_HALF_WINDOW) {
                decoded += 1;
                assert_eq!(d.mib.n_rb, cell.n_rb, "{name} sfn {sfn}");
                assert_eq!(d.ports, cell.ports, "{name} sfn {sfn}");
                assert_eq!(d.mib.sfn, sfn, "{name}");
                assert_eq!(d.mib.phich_duration, PhichDuration::Normal, "{name}");
                assert_eq!(d.mib.phich_resource, PhichResource::One, "{name}");
            }
            j += 1;
        }
        println!("{name}: MIB decoded in {decoded} of {frames} frames");
        assert!(frames > 0, "{name}: no subframe 0 in the capture");
        assert_eq!(
            decoded, frames,
            "{name}: MIB decoded in {decoded} of {frames} frames"
        );
    }
}

/// The time-domain PSS of N_ID_2 (useful part, no CP) at 1.92 Msps.
fn pss_time(n_id_2: u8, num: &Numerology) -> Vec<Complex32> {
    let mut g = ResourceGrid::new(num);
    let l = pss_symbol_in_slot(num.cp);
    for (n, v) in pss_sequence(n_id_2).iter().enumerate() {
        g.set(sync_subcarrier(num, n), l, *v);
    }
    let mut m = OfdmModulator::new(num);
    let cp = num.cp_len(l);
    let mut out = vec![Complex32::new(0.0, 0.0); cp + num.fft_size];
    m.modulate_symbol(l, g.symbol(l), &mut out);
    out[cp..].to_vec()
}

#[test]
fn real_capture_pci150_mib_decodes() {
    let Some(shared) = common::shared() else {
        return;
    };
    let path = shared
        .join("vectors")
        .join("real")
        .join("srsran_testdata_pci150_1p92.sigmf-meta");
    let (info, mut x) = read_capture(&path).expect("capture reads");
    assert_eq!(info.sample_rate, 1.92e6);
    let num = Numerology::central_6rb(CyclicPrefix::Normal);
    let pci = 150u16;
    // PSS timing: the peak of the time-domain correlation with N_ID_2 = 0.
    let p = pss_time((pci % 3) as u8, &num);
    let mut best = (0.0f32, 0usize);
    for lag in 0..x.len() - p.len() {
        let c: Complex32 = x[lag..lag + p.len()]
            .iter()
            .zip(&p)
            .map(|(a, b)| a * b.conj())
            .sum();
        if c.norm() > best.0 {
            best = (c.norm(), lag);
        }
    }
    let pss_body = best.1;
    let sf_start = pss_body as i64 - num.symbol_body_start(pss_symbol_in_slot(num.cp)) as i64;
    assert!(sf_start >= 0, "PSS too early for a whole subframe");
    let sf_start = sf_start as usize;
    // Fine CFO from the cyclic prefixes of that subframe (+-7.5 kHz unambiguous).
    let mut acc = Complex32::new(0.0, 0.0);
    for l in 0..num.symbols_per_subframe() {
        let s = sf_start + num.symbol_start(l);
        for i in 0..num.cp_len(l % 7) {
            if s + i + num.fft_size < x.len() {
                acc += x[s + i] * x[s + i + num.fft_size].conj();
            }
        }
    }
    let cfo = -f64::from(acc.arg()) * info.sample_rate
        / (2.0 * std::f64::consts::PI * num.fft_size as f64);
    for (n, v) in x.iter_mut().enumerate() {
        let ph = -2.0 * std::f64::consts::PI * cfo * n as f64 / info.sample_rate;
        *v *= Complex32::new(ph.cos() as f32, ph.sin() as f32);
    }
    // SSS: subframe 0 or 5?
    let rx = demodulate(&x, &num, sf_start as f64).expect("subframe inside the capture");
    let l = sss_symbol_in_slot(num.cp);
    let r: Vec<Complex32> = (0..SYNC_LEN)
        .map(|n| rx.grid.get(sync_subcarrier(&num, n), l))
        .collect();
    let s0 = rho(&r, &sss_sequence(pci / 3, (pci % 3) as u8, 0));
    let s5 = rho(&r, &sss_sequence(pci / 3, (pci % 3) as u8, 5));
    println!("pci150: PSS body at {pss_body}, subframe at {sf_start}, cfo {cfo:.1} Hz, SSS rho sf0 {s0:.3} sf5 {s5:.3}");
    let frame_start = if s0 > s5 {
        sf_start
    } else {
        sf_start
            .checked_sub(5 * num.samples_per_subframe())
            .expect("subframe 0 precedes the PSS of subframe 5 in the capture")
    };
    assert!(s0.max(s5) > 0.8, "SSS of pci 150 not found");
    let d = decode_mib(&x, &num, pci, frame_start as f64, CHEST_HALF_WINDOW_REAL)
        .expect("MIB decodes with a passing CRC");
    println!("pci150: {d:?}");
    assert_eq!(d.ports, 2);
    assert_eq!(d.mib.n_rb, 50);
    assert_eq!(d.mib.phich_duration, PhichDuration::Normal);
    assert_eq!(d.mib.phich_resource, PhichResource::One);
    assert_eq!(d.mib.sfn >> 2, 7);
}
