#!/usr/bin/env python3
"""Sionna RT's own paths on one brick box, printed as the reference of the test
`sionna_rt_coefficients_reproduce_sionna_rts_diffracted_paths_in_gain_and_phase` (tests/it/trace_cli.rs),
with each receiver's total field, which shows where Sionna's lossy-wedge coefficient keeps the field continuous.

Outside the build and CI, like bench/compare_sionna.py (same venv: `pip install sionna-rt mapbox-earcut`,
`apt-get install libllvm19`, DRJIT_LIBLLVM_PATH at libLLVM.so.19.1). Run from the repo root after
`cargo build --release`:

    python bench/sionna_wedge.py

The box [-100, 0] x [-100, 0] x [0, 50] m (ITU brick, a 10 m slab), transmitter (-50, 10, 10), 2.1 GHz,
isotropic vertical antennas, receivers at x = 10, z = 10 just either side of the north wall's reflection
boundary (y = 2) and of the corner's shadow boundary (y = -2). Rows: receiver, interaction types (0 LOS,
1 specular, 8 diffraction), length m, gain dB, phase rad (with the delay); then the receiver's total field.

    python bench/sionna_wedge.py --grazing [CELLNAV]

compares our sionna-rt diffraction with Sionna's for receivers ever closer to the plane of a face (see
`grazing`), where Sionna's form makes the diffracted field vanish and its float32 loses digits, and

    python bench/sionna_wedge.py --touching [CELLNAV]

lists both tracers' diffractions on two touching boxes (see `touching`).
"""
import importlib.util
import json
import os
import subprocess
import sys
import tempfile

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
C = 299792458.0
F = 2.1e9
TX = (-50.0, 10.0, 10.0)
RX = [(10.0, 2.001, 10.0), (10.0, 1.999, 10.0), (10.0, -1.999, 10.0), (10.0, -2.001, 10.0)]


def grazing():
    """`--grazing`: the same box, receivers r = 50 m from the corner edge (0, 0) at delta degrees from the plane
    of the east wall (the n-face, which the transmitter does not light; GRAZING_FACE=lit: of the north wall, the
    0-face it lights; GRAZING_BASE_Z lifts the scene), our sionna-rt gain against Sionna's.
    Sionna's form makes the diffracted field vanish on a face (D1 - D4 and D2 - D3 both go to zero as
    phi -> n pi), so near the face each term is a small difference of order-one numbers."""
    spec = importlib.util.spec_from_file_location("compare_sionna", os.path.join(HERE, "compare_sionna.py"))
    cs = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cs)
    work = tempfile.mkdtemp(prefix="sionna_grazing_")
    z0 = float(os.environ.get("GRAZING_BASE_Z", "0"))
    mp = os.path.join(work, "box.json")
    json.dump({"boxes": [{"min": [-100, -100, z0], "max": [0, 0, z0 + 50], "material": "brick", "id": "b"}]},
              open(mp, "w"))
    tx = (-50.0, 10.0, z0 + 10.0)
    deltas = [3.0, 1.0, 0.3, 0.1, 0.03, 0.01, 0.003]
    if os.environ.get("GRAZING_FACE", "unlit") == "lit":
        # In front of the north wall (the 0-face, which the transmitter lights), delta above its plane.
        rx = [(float(-50 * np.cos(np.radians(d))), float(50 * np.sin(np.radians(d))), z0 + 10.0) for d in deltas]
    else:
        rx = [(float(50 * np.sin(np.radians(d))), float(-50 * np.cos(np.radians(d))), z0 + 10.0) for d in deltas]
    rp = os.path.join(work, "rx.csv")
    open(rp, "w").write("x_m,y_m,z_m\n" + "".join(f"{x},{y},{z}\n" for x, y, z in rx))
    sj, out = os.path.join(work, "scene.json"), os.path.join(work, "paths.csv")
    cellnav = sys.argv[2] if len(sys.argv) > 2 else "target/release/cellnav"
    subprocess.run([cellnav, "trace", "--map", mp, "--tx=" + ",".join(map(str, tx)), "--rx", rp, "--max-order", "1",
                    "--carrier-hz", str(F), "--diffraction", "--diffraction-coefficients", "sionna-rt",
                    "--scene-json", sj, "--out", out], check=True, capture_output=True)
    ours = {}
    for l in open(out).read().splitlines()[1:]:
        r, kind, order, length, g, ph = l.split(",")
        ours.setdefault(int(r), []).append((kind, int(order), float(length), float(g)))
    a = type("A", (), {"carrier_hz": F, "max_order": 1, "no_diffraction": False, "samples": 10_000_000,
                       "dump_diffraction": False})()
    theirs, _ = cs.run_sionna(a, cs.build_sionna_scene(json.load(open(sj)), work), list(tx), rx)
    print("delta_deg length_m ours_db sionna_db dG_db")
    for i, d in enumerate(deltas):
        for io, js, _ in cs.match_diffractions(ours.get(i, []), theirs.get(i, [])):
            o, t = ours[i][io], theirs[i][js]
            print(f"{d:g} {o[2]:.4f} {o[3]:.4f} {t[3]:.4f} {t[3] - o[3]:+.4f}")


def touching():
    """`--touching`: two brick boxes against each other along x = 0, A [-100, 0] x [-100, 0] x [0, 20] and
    B [0, 100] x [-100, 0] x [0, 30], their facades y = 0 flush, so that below 20 m the corner line (0, 0) is a
    flat facade; tx and rx in front at 10 m. Prints every first-order diffraction of both tracers with its point:
    Sionna diffracts on each box's own wedge there (one face of each is the covered party wall)."""
    spec = importlib.util.spec_from_file_location("compare_sionna", os.path.join(HERE, "compare_sionna.py"))
    cs = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cs)
    work = tempfile.mkdtemp(prefix="sionna_touching_")
    mp = os.path.join(work, "boxes.json")
    json.dump({"boxes": [{"min": [-100, -100, 0], "max": [0, 0, 20], "material": "brick", "id": "a"},
                         {"min": [0, -100, 0], "max": [100, 0, 30], "material": "brick", "id": "b"}]}, open(mp, "w"))
    tx = (-30.0, 40.0, 10.0)
    rx = [(30.0, 40.0, 10.0), (60.0, 20.0, 10.0), (20.0, 5.0, 10.0)]
    rp = os.path.join(work, "rx.csv")
    open(rp, "w").write("x_m,y_m,z_m\n" + "".join(f"{x},{y},{z}\n" for x, y, z in rx))
    sj, out = os.path.join(work, "scene.json"), os.path.join(work, "paths.csv")
    cellnav = sys.argv[2] if len(sys.argv) > 2 else "target/release/cellnav"
    r = subprocess.run([cellnav, "trace", "--map", mp, "--tx=" + ",".join(map(str, tx)), "--rx", rp, "--max-order",
                        "1", "--carrier-hz", str(F), "--diffraction", "--diffraction-coefficients", "sionna-rt",
                        "--scene-json", sj, "--out", out], check=True, capture_output=True, text=True)
    print("ours:", r.stdout.strip())
    for l in open(out).read().splitlines()[1:]:
        if ",diffraction," in l:
            print("  ours", l)
    a = type("A", (), {"carrier_hz": F, "max_order": 1, "no_diffraction": False, "samples": 10_000_000,
                       "dump_diffraction": True})()
    theirs, diffr = cs.run_sionna(a, cs.build_sionna_scene(json.load(open(sj)), work), list(tx), rx)
    for d in diffr:
        p = theirs[d["rx"]][d["k"]]
        print(f"  sionna rx {d['rx']} length {p[2]:.4f} gain {p[3]:.4f} point {np.round(d['q'], 3).tolist()} "
              f"interior {d['interior_deg']:.1f} deg")


def main():
    if len(sys.argv) > 1 and sys.argv[1] == "--grazing":
        return grazing()
    if len(sys.argv) > 1 and sys.argv[1] == "--touching":
        return touching()
    spec = importlib.util.spec_from_file_location("compare_sionna", os.path.join(HERE, "compare_sionna.py"))
    cs = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cs)
    work = tempfile.mkdtemp(prefix="sionna_wedge_")
    mp = os.path.join(work, "box.json")
    json.dump({"boxes": [{"min": [-100, -100, 0], "max": [0, 0, 50], "material": "brick", "id": "b"}]}, open(mp, "w"))
    rp = os.path.join(work, "rx.csv")
    open(rp, "w").write("x_m,y_m,z_m\n" + "".join(f"{x},{y},{z}\n" for x, y, z in RX))
    sj = os.path.join(work, "scene.json")
    cellnav = sys.argv[1] if len(sys.argv) > 1 else "target/release/cellnav"
    subprocess.run([cellnav, "trace", "--map", mp, "--tx=" + ",".join(map(str, TX)), "--rx", rp, "--max-order", "1",
                    "--carrier-hz", str(F), "--scene-json", sj, "--out", os.path.join(work, "paths.csv")],
                   check=True, capture_output=True)
    os.environ.setdefault("DRJIT_LIBLLVM_PATH", "/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1")
    import mitsuba as mi

    mi.set_variant("llvm_ad_mono_polarized")
    import sionna.rt as rt

    scene = rt.load_scene(cs.build_sionna_scene(json.load(open(sj)), work))
    scene.frequency = F
    scene.tx_array = rt.PlanarArray(num_rows=1, num_cols=1, pattern="iso", polarization="V")
    scene.rx_array = rt.PlanarArray(num_rows=1, num_cols=1, pattern="iso", polarization="V")
    scene.add(rt.Transmitter(name="tx", position=mi.Point3f(*TX)))
    for i, r in enumerate(RX):
        scene.add(rt.Receiver(name=f"rx{i}", position=mi.Point3f(*r)))
    paths = rt.PathSolver()(scene, max_depth=1, los=True, specular_reflection=True, diffuse_reflection=False,
                            refraction=False, diffraction=True, edge_diffraction=False,
                            diffraction_lit_region=True, samples_per_src=1_000_000, synthetic_array=True)
    ar, ai = paths.a
    a = np.array(ar)[:, 0, 0, 0, :] + 1j * np.array(ai)[:, 0, 0, 0, :]
    tau = np.array(paths.tau)
    tau = tau[:, 0, :] if tau.ndim == 3 else tau[:, 0, 0, 0, :]
    valid = np.array(paths.valid)
    valid = valid[:, 0, :] if valid.ndim == 3 else valid[:, 0, 0, 0, :]
    inter = np.array(paths.interactions)
    inter = inter[:, :, 0, :] if inter.ndim == 4 else inter[:, :, 0, 0, 0, :]
    for i in range(len(RX)):
        total = 0j
        for p in np.nonzero(valid[i])[0]:
            v = a[i, p] * np.exp(-2j * np.pi * F * tau[i, p])
            total += v
            print(i, [int(t) for t in inter[:, i, p]], f"{tau[i, p] * C:.4f}", f"{20 * np.log10(abs(a[i, p])):.3f}",
                  f"{np.angle(v):.3f}")
        print(f"rx {i} total field {abs(total):.4e} ({20 * np.log10(abs(total)):.2f} dB)")


if __name__ == "__main__":
    main()
