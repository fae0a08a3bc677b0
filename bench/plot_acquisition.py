#!/usr/bin/env python3
"""The acquisition figures of docs/acquisition.md as PNGs, from the CSVs the benches write.

Pairs sharing N_ID_2 against separation (acquire_pairs) and detection against SNR (acquire_sensitivity).

Usage: bench/plot_acquisition.py CSV... [--out docs/figures/] [--doc docs/acquisition.md]
  Each CSV is told apart by its header: `CELLNAV_CSV=F cargo bench --bench acquire_pairs` (any number of
  runs, e.g. one per CELLNAV_SNR) and `CELLNAV_CSV=F cargo bench --bench acquire_sensitivity` (one per
  CELLNAV_MS). Writes acquire_pairs.png if pairs CSVs are given and acquire_sensitivity.png if
  sensitivity CSVs are. srsRAN cell_search's reference figures are read from --doc's srsRAN table
  ("found with MIB" from 1 s captures, 6 PRB), so the figure and the table cannot disagree.
Needs matplotlib (e.g. `python3 -m venv /tmp/plotenv && /tmp/plotenv/bin/pip install matplotlib`).
Bad input: a one-line error naming it, exit 2.
"""

import argparse
import csv
import math
import os
import re
import sys

PAIRS_HEADER = "snr_db,sep_us,diff_db,trials,cells,found,stronger,weaker,neither,wrong"
COUNT_COLUMNS = {"trials", "cells", "found", "stronger", "weaker", "neither", "wrong"}
SENS_HEADER = "kind,capture_ms,snr_db,trials,found,mib,wrong_pci,timing_slips"

# The limit for pairs (issue 23): both cells of one N_ID_2 found from this separation up, us.
PAIR_LIMIT_US = 0.3
# The detection targets (issue 23, docs/acquisition.md "Weaker cells"): capture ms, per-RE SNR
# dB, minimum fraction of trials with the right PCI and timing.
TARGETS = [(200.0, -16.0, 0.90), (1000.0, -18.0, 0.80)]
# Two-sided 95 % normal quantile for the Wilson intervals drawn as error bars.
Z95 = 1.96

DURATION_STYLE = {40.0: "#1f77b4", 200.0: "#d62728", 1000.0: "#2ca02c"}
DIFF_STYLE = {0.0: ("#1f77b4", "o", 8), 3.0: ("#ff7f0e", "s", 6), 6.0: ("#2ca02c", "^", 5)}


class InputError(Exception):
    """Bad input: its message names it."""


def fail(msg):
    print(f"error: {msg}", file=sys.stderr)
    sys.exit(2)


def wilson(k, n):
    """The 95 % Wilson interval of k successes in n trials (sensible at 0 and n, unlike k/n +- ...)."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    den = 1 + Z95 * Z95 / n
    mid = (p + Z95 * Z95 / (2 * n)) / den
    half = Z95 * math.sqrt(p * (1 - p) / n + Z95 * Z95 / (4 * n * n)) / den
    return (max(0.0, mid - half), min(1.0, mid + half))


def read_csvs(paths):
    pairs, sens = [], []
    for path in paths:
        try:
            with open(path, newline="") as f:
                lines = f.read().splitlines()
        except OSError as e:
            raise InputError(f"{path}: cannot read: {e.strerror}")
        if not lines:
            raise InputError(f"{path}: empty")
        header = lines[0].strip()
        if header not in (PAIRS_HEADER, SENS_HEADER):
            raise InputError(f"{path}: not a CSV of acquire_pairs or acquire_sensitivity (header {header!r})")
        rows = list(csv.DictReader(lines))
        if not rows:
            raise InputError(f"{path}: a header but no points")
        try:
            if header == PAIRS_HEADER:
                pairs += [{k: (int(v) if k in COUNT_COLUMNS else float(v)) for k, v in r.items()} for r in rows]
            else:
                for r in rows:
                    sens.append(
                        {
                            "kind": r["kind"],
                            "ms": float(r["capture_ms"]),
                            "snr": float(r["snr_db"]) if r["snr_db"] else None,
                            **{k: int(r[k]) for k in ("trials", "found", "mib", "wrong_pci", "timing_slips")},
                        }
                    )
        except (ValueError, TypeError, KeyError) as e:
            raise InputError(f"{path}: bad row: {e}")
        for r in pairs + sens:
            if r["trials"] <= 0:
                raise InputError(f"{path}: a point with no trials: {r}")
        for r in sens:
            if r["kind"] not in ("signal", "noise") or (r["kind"] == "signal") != (r["snr"] is not None):
                raise InputError(f"{path}: a row of unknown kind or without its SNR: {r}")
    return pairs, sens


def srsran_reference(doc):
    """(per-RE SNR dB, found with MIB, trials) from the srsRAN cell_search table in docs/acquisition.md."""
    try:
        with open(doc) as f:
            text = f.read()
    except OSError as e:
        raise InputError(f"{doc}: cannot read: {e.strerror}")
    head = text.find("srsRAN cell_search (1 s): found with MIB")
    if head < 0:
        raise InputError(f"{doc}: no srsRAN cell_search table")
    out = []
    for line in text[head:].splitlines()[2:]:
        m = re.match(r"\|\s*(-?\d+(?:\.\d+)?)\s*\|\s*(\d+)/(\d+)\s*/", line)
        if not m:
            break
        out.append((float(m.group(1)), int(m.group(2)), int(m.group(3))))
    if not out:
        raise InputError(f"{doc}: the srsRAN cell_search table has no rows")
    return out


def trials_text(counts):
    counts = sorted(set(counts))
    return f"{counts[0]}" if len(counts) == 1 else f"{counts[0]}-{counts[-1]}"


def plot_pairs(plt, pairs, out):
    snrs = sorted({r["snr_db"] for r in pairs}, reverse=True)
    fig, axes = plt.subplots(len(snrs), 2, figsize=(10, 2.9 * len(snrs) + 1.4), sharex=True, squeeze=False)
    seps = sorted({r["sep_us"] for r in pairs})
    x_lo, x_hi = 0.0, max(1.6, seps[-1] + 0.1)
    for row, snr in enumerate(snrs):
        here = [r for r in pairs if r["snr_db"] == snr]
        columns = [
            ("stronger", f"stronger cell, at {snr:g} dB per RE"),
            ("weaker", f"weaker cell, at {snr:g} dB per RE minus the difference"),
        ]
        for col, (which, title) in enumerate(columns):
            ax = axes[row][col]
            ax.axvspan(x_lo, PAIR_LIMIT_US, color="0.9", zorder=0, label="below the issue's 0.3 us limit")
            ax.axvline(PAIR_LIMIT_US, color="0.35", linestyle=":", linewidth=1.2, zorder=1)
            for diff in sorted({r["diff_db"] for r in here}):
                pts = sorted((r["sep_us"], r[which], r["trials"]) for r in here if r["diff_db"] == diff)
                color, marker, size = DIFF_STYLE.get(diff, ("0.3", "x", 6))
                name = "equal power (\"weaker\": the later cell)" if diff == 0 else f"{diff:g} dB apart"
                ax.plot(
                    [p[0] for p in pts],
                    [p[1] / p[2] for p in pts],
                    color=color,
                    marker=marker,
                    markersize=size,
                    linewidth=1.5,
                    label=name,
                    zorder=3,
                )
            if all(r[which] == r["trials"] for r in here):
                # Coinciding lines hide each other: say so rather than offset the data.
                ax.text((PAIR_LIMIT_US + x_hi) / 2, 0.75, f"every line at 1.0:\nfound in all {trials_text(r['trials'] for r in here)}"
                        " trials\nat every point", ha="center", va="center", fontsize=9,
                        bbox={"facecolor": "white", "edgecolor": "0.7"})
            ax.set_xlim(x_lo, x_hi)
            ax.set_xticks([0.3 * i for i in range(int(x_hi / 0.3) + 1)])
            ax.set_ylim(-0.03, 1.05)
            ax.grid(True, color="0.85")
            ax.set_title(title, fontsize=11)
            if col == 0:
                ax.set_ylabel("fraction of trials found")
            if row == len(snrs) - 1:
                ax.set_xlabel("delay separation of the two cells (us)")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), frameon=False, fontsize=10)
    fig.suptitle(
        "Two cells sharing N_ID_2: found = right PCI, frame start within 0.5 sample\n"
        f"25 PRB, 7.68 Msps, 40 ms, carrier offsets within +-100 Hz; "
        f"{trials_text(r['trials'] for r in pairs)} trials per point",
        fontsize=12,
    )
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    path = os.path.join(out, "acquire_pairs.png")
    save_png(fig, path)
    plt.close(fig)
    return path


def save_png(fig, path):
    """A 256-colour PNG: line charts need few colours, and the docs' figures must stay small."""
    from io import BytesIO

    from PIL import Image

    buf = BytesIO()
    fig.savefig(buf, dpi=100, format="png")
    buf.seek(0)
    Image.open(buf).convert("RGB").quantize(colors=256).save(path, optimize=True)


def plot_sensitivity(plt, MultipleLocator, sens, srsran, out):
    signal = [r for r in sens if r["kind"] == "signal"]
    if not signal:
        raise InputError("the sensitivity CSVs have no signal points")
    fig, (ax_f, ax_m) = plt.subplots(1, 2, figsize=(11, 6.3), sharey=True)
    caption = []
    for ms in sorted({r["ms"] for r in signal}):
        pts = sorted((r["snr"], r["found"], r["mib"], r["trials"]) for r in signal if r["ms"] == ms)
        color = DURATION_STYLE.get(ms, "0.3")
        name = f"{ms / 1000:g} s" if ms >= 1000 else f"{ms:g} ms"
        caption.append(f"{name}: {trials_text(p[3] for p in pts)}")
        for ax, k in ((ax_f, 1), (ax_m, 2)):
            x = [p[0] for p in pts]
            y = [p[k] / p[3] for p in pts]
            ci = [wilson(p[k], p[3]) for p in pts]
            err = [[yy - lo for yy, (lo, _) in zip(y, ci)], [hi - yy for yy, (_, hi) in zip(y, ci)]]
            ax.errorbar(
                x, y, yerr=err, color=color, marker="o", markersize=5, linewidth=1.8, capsize=2.5,
                elinewidth=0.9, label=f"cellnav, {name} captures", zorder=3,
            )
    for ms, snr, frac in TARGETS:
        color = DURATION_STYLE.get(ms, "0.3")
        name = f"{ms / 1000:g} s" if ms >= 1000 else f"{ms:g} ms"
        ax_f.plot([snr], [frac], marker="*", markersize=15, color=color, markeredgecolor="black", zorder=4,
                  linestyle="none", label=f"target: >= {frac:.0%} at {snr:g} dB from {name}")
        ax_f.annotate("", xy=(snr, frac + 0.09), xytext=(snr, frac), zorder=4,
                      arrowprops={"arrowstyle": "->", "color": color, "lw": 1.5})
    snr_cellnav = [r["snr"] for r in signal]
    x_lo = min(snr_cellnav + [t[1] for t in TARGETS]) - 1
    x_hi = max(snr_cellnav) + 1
    shown = [p for p in srsran if x_lo <= p[0] <= x_hi]
    sx = [s for s, _, _ in shown]
    sy = [k / n for _, k, n in shown]
    ax_m.plot(sx, sy, color="black", linestyle="--", marker="D", markersize=5, linewidth=1.3,
              label="srsRAN cell_search (1 s, 6 PRB, 2 ports,\nCFO +-5 kHz; reports only with MIB)", zorder=2)
    for ax, title in ((ax_f, "cell found: right PCI, frame start within 1 sample"),
                      (ax_m, "MIB decoded (CRC, right N_RB and ports)")):
        ax.set_xlim(x_lo, x_hi)
        ax.xaxis.set_major_locator(MultipleLocator(2))
        ax.set_ylim(-0.03, 1.05)
        ax.grid(True, color="0.85")
        ax.set_xlabel("per-RE SNR (dB)")
        ax.set_title(title, fontsize=11)
    ax_f.set_ylabel("fraction of trials (bars: 95 % interval)")
    # One legend for both panels, below them: the curves fill the panels' corners from 40 ms to 1 s.
    seen = {}
    for ax in (ax_f, ax_m):
        for h, lab in zip(*ax.get_legend_handles_labels()):
            seen.setdefault(lab, h)
    fig.legend(list(seen.values()), list(seen.keys()), loc="lower center", ncol=3, fontsize=9.5, frameon=False)
    n_srs = trials_text(n for _, _, n in srsran)
    noise = []
    for ms in sorted({r["ms"] for r in sens if r["kind"] == "noise"}):
        rows = [r for r in sens if r["kind"] == "noise" and r["ms"] == ms]
        name = f"{ms / 1000:g} s" if ms >= 1000 else f"{ms:g} ms"
        noise.append(f"{sum(r['wrong_pci'] for r in rows)} of {sum(r['trials'] for r in rows)} at {name}")
    wrong = sum(r["wrong_pci"] for r in signal)
    fig.suptitle(
        "Blind acquisition of one cell: 25 PRB, 7.68 Msps, random PCI, SFN and start, CFO uniform in +-20 kHz\n"
        f"trials per point: {', '.join(caption)}; srsRAN (6 PRB, 1.92 Msps, from docs/acquisition.md): {n_srs}\n"
        f"PCIs not on the air: {wrong} in {sum(r['trials'] for r in signal)} trials; noise-only captures that gave "
        f"a cell: {', '.join(noise) if noise else 'not run'}",
        fontsize=11,
    )
    fig.tight_layout(rect=(0, 0.12, 1, 1))
    path = os.path.join(out, "acquire_sensitivity.png")
    save_png(fig, path)
    plt.close(fig)
    return path


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("csv", nargs="+", help="CSVs written by the benches with CELLNAV_CSV")
    ap.add_argument("--out", default="docs/figures", help="folder for the PNGs (default docs/figures)")
    ap.add_argument("--doc", default="docs/acquisition.md", help="the doc holding the srsRAN table")
    args = ap.parse_args()
    if not os.path.isdir(args.out):
        fail(f"--out {args.out}: not a folder")
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.ticker import MultipleLocator
    except ImportError:
        fail("matplotlib: not installed (python3 -m venv /tmp/plotenv && /tmp/plotenv/bin/pip install matplotlib)")
    try:
        pairs, sens = read_csvs(args.csv)
        written = []
        if pairs:
            written.append(plot_pairs(plt, pairs, args.out))
        if sens:
            written.append(plot_sensitivity(plt, MultipleLocator, sens, srsran_reference(args.doc), args.out))
    except InputError as e:
        fail(str(e))
    for p in written:
        print(f"wrote {p} ({os.path.getsize(p) // 1024} kB)")


if __name__ == "__main__":
    main()
