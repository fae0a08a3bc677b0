#!/usr/bin/env python3
"""The planner's benefit when the world is not its map (issue 18 item 5): every scenario flown once on
its own map and then through N perturbed worlds (`[world]` seeds 1..N), measurement level, printed as a
markdown table (docs/replay_channel.md, "A world that is not the map").

    python3 bench/world_sweep.py --cellnav target/release/cellnav --worlds 20 --runs 10 \
        scenarios/default.toml scenarios/delft.toml ...

Each world is the scenario with a `[world]` table appended (height sigma, shift sigma, missing fraction as
given, vegetation from the map file), written beside the scenario so its relative map path still holds, and
removed afterwards. A world whose replay refuses (a tower inside a shifted building, a planned route equal
to the shortest with nothing flagged) is counted and listed, not averaged.
"""

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile


def replay(cellnav, scenario, runs, signal, out):
    cmd = [cellnav, "replay", scenario, "--out", out, "--runs", str(runs), "--signal-runs", str(signal)]
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        err = [l for l in p.stderr.splitlines() if l.startswith("error:")]
        return None, (err[0] if err else p.stderr.strip().splitlines()[-1:])
    with open(os.path.join(out, "report.json")) as f:
        return json.load(f), None


def figures(rep, level):
    lv = rep[level + "_level"]
    s, p = lv["paths"]["shortest"], lv["paths"]["planned"]
    return s["rmse_2d_m"], p["rmse_2d_m"], s["max_error_2d_m"], p["max_error_2d_m"]


def red(a, b):
    return 100.0 * (1.0 - b / a) if a > 0 else 0.0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cellnav", default="target/release/cellnav")
    ap.add_argument("--worlds", type=int, default=20)
    ap.add_argument("--first-world", type=int, default=1)
    ap.add_argument("--runs", type=int, default=10, help="measurement-level runs per world")
    ap.add_argument("--signal", type=int, default=0, help="signal-level runs per world")
    ap.add_argument("--height", type=float, default=1.0)
    ap.add_argument("--shift", type=float, default=0.5)
    ap.add_argument("--missing", type=float, default=0.05)
    ap.add_argument("--json", help="write every world's figures here")
    ap.add_argument("--thresholds", help="rewrite [planner] thresholds (calibrated, calibrated_traced, fixed) "
                    "in every flown copy, the map's included")
    ap.add_argument("scenarios", nargs="+")
    a = ap.parse_args()
    level = "signal" if a.signal > 0 else "measurement"
    rows, dump = [], {}
    for sc in a.scenarios:
        text = open(sc).read()
        if "\n[world]" in text:
            print(f"{sc}: has a [world] table already, skipped", file=sys.stderr)
            continue
        if a.thresholds:
            text, n = re.subn(r'(?m)^thresholds = "[a-z_]+"', f'thresholds = "{a.thresholds}"', text)
            if n != 1:
                print(f"{sc}: no single [planner] thresholds line to rewrite, skipped", file=sys.stderr)
                continue
        with tempfile.TemporaryDirectory() as tmp:
            map_sc = sc
            if a.thresholds:
                map_sc = os.path.join(os.path.dirname(os.path.abspath(sc)), f".world_sweep_{os.getpid()}_map.toml")
                with open(map_sc, "w") as f:
                    f.write(text)
            try:
                base, err = replay(a.cellnav, map_sc, a.runs, a.signal, os.path.join(tmp, "map"))
            finally:
                if map_sc != sc:
                    os.remove(map_sc)
            if base is None:
                print(f"{sc}: {err}", file=sys.stderr)
                continue
            b = figures(base, level)
            th = base["thresholds"]
            print(f"{sc}: thresholds {th['source']}: [{th['tau_min_m']}, {th['tau_max_m']}] m on its map",
                  file=sys.stderr)
            worlds, refused = [], []
            for seed in range(a.first_world, a.first_world + a.worlds):
                tmp_sc = os.path.join(os.path.dirname(os.path.abspath(sc)), f".world_sweep_{os.getpid()}.toml")
                with open(tmp_sc, "w") as f:
                    f.write(text + f"\n[world]\nheight_sigma_m = {a.height}\nshift_sigma_m = {a.shift}\n"
                            f"missing_fraction = {a.missing}\nseed = {seed}\n")
                try:
                    rep, err = replay(a.cellnav, tmp_sc, a.runs, a.signal, os.path.join(tmp, f"w{seed}"))
                finally:
                    os.remove(tmp_sc)
                if rep is None:
                    refused.append((seed, err))
                    continue
                w = rep["world"]
                worlds.append({
                    "seed": seed,
                    "window": [rep["thresholds"]["tau_min_m"], rep["thresholds"]["tau_max_m"]],
                    "fig": figures(rep, level),
                    "missing": w["perturbation"]["missing"],
                    "inside_m": w["route_inside_world_buildings_m"],
                    "buildings": w["perturbation"]["buildings"],
                })
            dump[sc] = {"map": b, "window": [th["tau_min_m"], th["tau_max_m"]], "worlds": worlds,
                        "refused": refused}
            rows.append((sc, b, worlds, refused))
    print(f"| scenario | on its map: shortest / planned RMSE [m], reduction | {a.worlds} perturbed worlds: "
          f"shortest / planned RMSE [m] (mean) | RMSE reduction: mean, median, min .. max | max-error "
          f"reduction, mean | worlds where the planned route is worse | worlds with a missing building | "
          f"refused |")
    print("|---|---|---|---|---|---|---|---|")
    for sc, b, worlds, refused in rows:
        name = os.path.basename(sc)
        on_map = f"{b[0]:.2f} / {b[1]:.2f}, {red(b[0], b[1]):.1f} %"
        if not worlds:
            print(f"| {name} | {on_map} | - | - | - | - | - | {len(refused)} |")
            continue
        rr = [red(w["fig"][0], w["fig"][1]) for w in worlds]
        rm = [red(w["fig"][2], w["fig"][3]) for w in worlds]
        s = statistics.mean(w["fig"][0] for w in worlds)
        p = statistics.mean(w["fig"][1] for w in worlds)
        worse = sum(1 for x in rr if x < 0)
        miss = sum(1 for w in worlds if w["missing"])
        print(f"| {name} | {on_map} | {s:.2f} / {p:.2f} | {statistics.mean(rr):.1f} %, "
              f"{statistics.median(rr):.1f} %, {min(rr):.1f} .. {max(rr):.1f} % | {statistics.mean(rm):.1f} % | "
              f"{worse} | {miss} | {len(refused)} |")
    for sc, _, _, refused in rows:
        for seed, err in refused:
            print(f"- {os.path.basename(sc)}, world seed {seed}: {err}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(dump, f, indent=1)


if __name__ == "__main__":
    main()
