//! The multipath error envelope of the receiver (the paper's Fig. 3): pseudorange bias against the
//! reflection's excess delay for amplitudes 0.5 and 0.8 and phases 0 and pi, at 3 MHz (15 PRB) and
//! 20 MHz (100 PRB), for the tracker's first-path estimator and a plain early-late DLL.
//! Run: `cargo bench --bench multipath_envelope` (prints a table; writes
//! docs/figures/multipath_envelope.svg).

use receiver::track::bias::{multipath_bias_m, Discriminator, Tap};
use std::fmt::Write as _;

fn main() {
    let taus: Vec<f64> = (0..=60).map(|i| i as f64 * 2.5).collect();
    let mut svg = String::new();
    let (w, h) = (900.0, 700.0);
    let _ = write!(svg, "<svg xmlns='http://www.w3.org/2000/svg' width='{w}' height='{h}' font-family='sans-serif' font-size='12'>");
    let panels = [(15u16, "3 MHz (15 PRB)"), (100u16, "20 MHz (100 PRB)")];
    for (pi, (n_rb, title)) in panels.iter().enumerate() {
        let y0 = 40.0 + pi as f64 * 330.0;
        let (px, pw, ph) = (70.0, 780.0, 260.0);
        let ymax = if *n_rb == 15 { 40.0 } else { 10.0 };
        let _ = write!(svg, "<text x='{px}' y='{}'>{title}: bias (m) vs excess delay (m); solid: first path, dashed: early-late DLL</text>", y0 - 8.0);
        let _ = write!(
            svg,
            "<rect x='{px}' y='{y0}' width='{pw}' height='{ph}' fill='none' stroke='black'/>"
        );
        let _ = write!(
            svg,
            "<line x1='{px}' y1='{}' x2='{}' y2='{}' stroke='#aaa'/>",
            y0 + ph / 2.0,
            px + pw,
            y0 + ph / 2.0
        );
        for (i, t) in [0.0, 50.0, 100.0, 150.0].iter().enumerate() {
            let x = px + t / 150.0 * pw;
            let _ = write!(svg, "<text x='{x}' y='{}'>{t}</text>", y0 + ph + 14.0);
            let _ = i;
        }
        let _ = write!(
            svg,
            "<text x='10' y='{}'>+{ymax}</text><text x='10' y='{}'>-{ymax}</text>",
            y0 + 10.0,
            y0 + ph
        );
        println!("\n{title}");
        println!(
            "{:>8} {:>10} {:>10} {:>10} {:>10} | early-late: same four",
            "tau_m", "a.5 ph0", "a.5 phpi", "a.8 ph0", "a.8 phpi"
        );
        let mut curves: Vec<(Discriminator, f64, f64, Vec<f64>)> = Vec::new();
        for disc in [Discriminator::FirstPath, Discriminator::EarlyLate] {
            for amp in [0.5, 0.8] {
                for phase in [0.0, std::f64::consts::PI] {
                    let b: Vec<f64> = taus
                        .iter()
                        .map(|&t| {
                            multipath_bias_m(&[Tap::from_excess(t, amp, phase)], *n_rb, disc)
                                .unwrap_or(f64::NAN)
                        })
                        .collect();
                    curves.push((disc, amp, phase, b));
                }
            }
        }
        for (i, t) in taus.iter().enumerate().step_by(4) {
            let row: Vec<String> = curves.iter().map(|c| format!("{:10.2}", c.3[i])).collect();
            println!("{t:8.1} {} | {}", row[..4].join(" "), row[4..].join(" "));
        }
        for (disc, amp, phase, b) in &curves {
            let color = match (*amp > 0.6, *phase > 1.0) {
                (false, false) => "#1f77b4",
                (false, true) => "#ff7f0e",
                (true, false) => "#2ca02c",
                (true, true) => "#d62728",
            };
            let dash = if *disc == Discriminator::EarlyLate {
                " stroke-dasharray='5,4'"
            } else {
                ""
            };
            let pts: Vec<String> = taus
                .iter()
                .zip(b)
                .map(|(t, v)| {
                    let x = px + t / 150.0 * pw;
                    let y = y0 + ph / 2.0 - (v / ymax).clamp(-1.0, 1.0) * ph / 2.0;
                    format!("{x:.1},{y:.1}")
                })
                .collect();
            let _ = write!(
                svg,
                "<polyline fill='none' stroke='{color}' stroke-width='1.5'{dash} points='{}'/>",
                pts.join(" ")
            );
        }
        let worst = |disc: Discriminator, from: f64| {
            curves
                .iter()
                .filter(|c| c.0 == disc)
                .flat_map(|c| {
                    taus.iter()
                        .zip(&c.3)
                        .filter(move |(t, _)| **t >= from)
                        .map(|(_, v)| v.abs())
                })
                .fold(0.0f64, f64::max)
        };
        println!(
            "worst |bias| for tau >= 30 m: first path {:.2} m, early-late {:.2} m",
            worst(Discriminator::FirstPath, 30.0),
            worst(Discriminator::EarlyLate, 30.0)
        );
    }
    let _ = write!(svg, "<text x='70' y='690'>blue a=0.5 phase 0, orange a=0.5 phase pi, green a=0.8 phase 0, red a=0.8 phase pi</text></svg>");
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/figures");
    let out = dir.join("multipath_envelope.svg");
    match std::fs::create_dir_all(&dir).and_then(|_| std::fs::write(&out, svg)) {
        Ok(()) => println!("\nwrote {}", out.display()),
        Err(e) => println!("\ncould not write {}: {e}", out.display()),
    }
}
