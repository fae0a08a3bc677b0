#!/usr/bin/env python3
"""Path-by-path comparison of `cellnav trace` with Sionna RT (outside the build and CI).

Setup (once):
    apt-get install -y libllvm19
    python3 -m venv /work/venv-sionna && /work/venv-sionna/bin/pip install sionna-rt mapbox-earcut
    export DRJIT_LIBLLVM_PATH=/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1
Run:
    /work/venv-sionna/bin/python bench/compare_sionna.py --cellnav target/release/cellnav \
        --map MAP --tx x,y,z --rx RX.csv [--max-order 2] [--out DIR]
or `--scenario scenarios/default.toml` for the default campus (its inline boxes, its tower, receivers every
5 m along the straight start-target line at the flight height).

Both tracers get the same faces (exported by `cellnav trace --scene-json`, triangulated here), the same ITU-R
P.2040 materials (Sionna's ITU slabs, 10 m thick so that they act as half-spaces), a ground plane (a large
rectangle at the same height, medium-dry ground), isotropic antennas with vertical polarisation, the same
receivers. Diffuse reflection and refraction are off in Sionna; its wedge diffraction is on (free edges off).
Printed per run: LOS status agreement, specular paths matched by length (order and kind equal, within 5 cm),
their length and gain differences, received power (sum of path powers) where the LOS is blocked, and the
strongest echo within 100 m after the first path.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

import numpy as np

C = 299_792_458.0


def parse_args():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--cellnav", default="target/release/cellnav")
    p.add_argument("--scenario")
    p.add_argument("--map")
    p.add_argument("--origin")
    p.add_argument("--tx")
    p.add_argument("--rx")
    p.add_argument("--max-order", type=int, default=2)
    p.add_argument("--carrier-hz", type=float, default=1.955e9)
    p.add_argument("--no-diffraction", action="store_true")
    p.add_argument("--diffraction-coefficients", choices=["luebbers", "sionna-rt"], default="luebbers",
                   help="our lossy-wedge coefficient: luebbers (what the replay flies) or sionna-rt (Sionna's own form, "
                        "to compare the geometry and the UTD terms path by path)")
    p.add_argument("--no-ground", action="store_true")
    p.add_argument("--samples", type=int, default=1_000_000)
    p.add_argument("--out", default=None)
    p.add_argument("--label", default="")
    p.add_argument("--grid", help="NX,NY,DZ: receivers on a lattice over the map's extent at DZ m above the ground"
                   " (instead of --rx); with --tx-rel FX,FY,DZ the transmitter at fractions of the extent")
    p.add_argument("--tx-rel")
    return p.parse_args()


def scenario_inputs(path, work):
    import tomllib

    t = tomllib.load(open(path, "rb"))
    boxes = []
    for b in t["map"]["buildings"]:
        if "min" in b:
            boxes.append({"min": b["min"], "max": b["max"], "material": b.get("material", "brick"), "id": b["id"]})
        else:
            xs = [q[0] for q in b["footprint"]]
            ys = [q[1] for q in b["footprint"]]
            boxes.append({"min": [min(xs), min(ys), b.get("z_min", 0.0)], "max": [max(xs), max(ys), b["height"]],
                          "material": b.get("material", "brick"), "id": b["id"]})
    mp = os.path.join(work, "map.json")
    json.dump({"boxes": boxes}, open(mp, "w"))
    tx = t["towers"][0]["position"]
    s, g = t["flight"]["start"], t["flight"]["target"]
    n = int(np.hypot(g[0] - s[0], g[1] - s[1]) // 5) + 1
    rx = [[s[0] + (g[0] - s[0]) * i / (n - 1), s[1] + (g[1] - s[1]) * i / (n - 1), s[2]] for i in range(n)]
    rp = os.path.join(work, "rx.csv")
    with open(rp, "w") as f:
        f.write("x_m,y_m,z_m\n")
        for r in rx:
            f.write(f"{r[0]},{r[1]},{r[2]}\n")
    return mp, ",".join(str(v) for v in tx), rp


def grid_inputs(a, work):
    """A lattice of receivers over the map's extent (cellnav's own frame, from a first trace's scene)."""
    probe = os.path.join(work, "probe.csv")
    open(probe, "w").write("x_m,y_m,z_m\n0,0,1e4\n")
    sj = os.path.join(work, "probe_scene.json")
    cmd = [a.cellnav, "trace", "--map", a.map, "--tx", "0,0,2e4", "--rx", probe, "--max-order", "0",
           "--ground", "--scene-json", sj, "--out", os.path.join(work, "probe_paths.csv")]
    if a.origin:
        cmd += ["--origin", a.origin]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"cellnav trace failed: {r.stderr.strip()}")
    sc = json.load(open(sj))
    P = np.array([p for f in sc["faces"] for ring in f["rings"] for p in ring])
    x0, y0, x1, y1 = P[:, 0].min(), P[:, 1].min(), P[:, 0].max(), P[:, 1].max()
    zg = sc["ground"]["z_m"]
    nx, ny, dz = (float(v) for v in a.grid.split(","))
    fx, fy, tz = (float(v) for v in a.tx_rel.split(","))
    tx = f"{x0 + fx * (x1 - x0)},{y0 + fy * (y1 - y0)},{zg + tz}"
    rp = os.path.join(work, "rx.csv")
    with open(rp, "w") as f:
        f.write("x_m,y_m,z_m\n")
        for i in range(int(nx)):
            for j in range(int(ny)):
                f.write(f"{x0 + (x1 - x0) * (i + 0.5) / nx},{y0 + (y1 - y0) * (j + 0.5) / ny},{zg + dz}\n")
    return a.map, tx, rp


def run_cellnav(a, mp, tx, rp, work):
    out = os.path.join(work, "paths.csv")
    sj = os.path.join(work, "scene.json")
    cmd = [a.cellnav, "trace", "--map", mp, "--tx", tx, "--rx", rp, "--max-order", str(a.max_order),
           "--carrier-hz", str(a.carrier_hz), "--scene-json", sj, "--out", out]
    if a.origin:
        cmd += ["--origin", a.origin]
    if not a.no_diffraction:
        cmd += ["--diffraction", "--diffraction-coefficients", a.diffraction_coefficients]
    if not a.no_ground:
        cmd.append("--ground")
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"cellnav trace failed: {r.stderr.strip()}")
    print(r.stdout.strip())
    inside = {int(l.split(" row ")[1].split()[0]) for l in r.stderr.splitlines() if "inside a building" in l}
    rows = [l.strip().split(",") for l in open(out).read().splitlines()[1:] if l.strip()]
    paths = {}
    for rx, kind, order, length, gdb, ph in rows:
        paths.setdefault(int(rx), []).append((kind, int(order), float(length), float(gdb)))
    return paths, json.load(open(sj)), inside


def write_ply(path, verts, tris):
    with open(path, "w") as f:
        f.write("ply\nformat ascii 1.0\n")
        f.write(f"element vertex {len(verts)}\nproperty float x\nproperty float y\nproperty float z\n")
        f.write(f"element face {len(tris)}\nproperty list uchar int vertex_index\nend_header\n")
        for v in verts:
            f.write(f"{v[0]:.6f} {v[1]:.6f} {v[2]:.6f}\n")
        for t in tris:
            f.write(f"3 {t[0]} {t[1]} {t[2]}\n")


def triangulate(face):
    import mapbox_earcut as earcut

    n = np.array(face["normal"], float)
    ax = [i for i in range(3) if i != int(np.argmax(np.abs(n)))]
    pts3 = [p for r in face["rings"] for p in r]
    pts2 = np.array([[p[ax[0]], p[ax[1]]] for p in pts3], float)
    ends = np.cumsum([len(r) for r in face["rings"]]).astype(np.uint32)
    idx = earcut.triangulate_float64(pts2, ends).reshape(-1, 3)
    out = []
    for t in idx:
        a, b, c = (np.array(pts3[i]) for i in t)
        # Orient every triangle with the face's outward normal (Sionna uses face normals).
        if np.dot(np.cross(b - a, c - a), n) < 0:
            t = [t[0], t[2], t[1]]
        out.append([pts3[t[0]], pts3[t[1]], pts3[t[2]]])
    return out


def build_sionna_scene(sc, work, extent_margin=2000.0):
    """One PLY per material (vertices welded at 1 mm so that wedges share edges), plus the ground."""
    meshes = {}
    allpts = []
    for f in sc["faces"]:
        m = sc["materials"][f["material"]]["name"]
        verts, index, tris = meshes.setdefault(m, ([], {}, []))
        for tri in triangulate(f):
            ids = []
            for p in tri:
                k = tuple(int(round(v * 1000)) for v in p)
                if k not in index:
                    index[k] = len(verts)
                    verts.append(p)
                ids.append(index[k])
            tris.append(ids)
            allpts.extend(tri)
    xml = ['<scene version="2.1.0">']
    used = set(meshes)
    if sc.get("ground"):
        used.add(sc["materials"][sc["ground"]["material"]]["name"])
    for m in sorted(used):
        xml.append(f'<bsdf type="itu-radio-material" id="mat-{m}"><string name="type" value="{m}"/>'
                   f'<float name="thickness" value="10.0"/></bsdf>')
    for m, (verts, _, tris) in meshes.items():
        fn = os.path.join(work, f"mesh_{m}.ply")
        write_ply(fn, verts, tris)
        xml.append(f'<shape type="ply" id="bld-{m}"><string name="filename" value="{fn}"/>'
                   f'<boolean name="face_normals" value="true"/><ref id="mat-{m}" name="bsdf"/></shape>')
    if sc.get("ground"):
        z = sc["ground"]["z_m"]
        P = np.array(allpts) if allpts else np.zeros((1, 3))
        x0, y0 = P[:, 0].min() - extent_margin, P[:, 1].min() - extent_margin
        x1, y1 = P[:, 0].max() + extent_margin, P[:, 1].max() + extent_margin
        fn = os.path.join(work, "ground.ply")
        write_ply(fn, [[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], [[0, 1, 2], [0, 2, 3]])
        m = sc["materials"][sc["ground"]["material"]]["name"]
        xml.append(f'<shape type="ply" id="ground"><string name="filename" value="{fn}"/>'
                   f'<boolean name="face_normals" value="true"/><ref id="mat-{m}" name="bsdf"/></shape>')
    xml.append("</scene>")
    fn = os.path.join(work, "scene.xml")
    open(fn, "w").write("\n".join(xml))
    return fn


def run_sionna(a, xml, tx, rxs):
    os.environ.setdefault("DRJIT_LIBLLVM_PATH", "/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1")
    import mitsuba as mi

    mi.set_variant("llvm_ad_mono_polarized")
    import sionna.rt as rt

    scene = rt.load_scene(xml)
    scene.frequency = a.carrier_hz
    scene.tx_array = rt.PlanarArray(num_rows=1, num_cols=1, pattern="iso", polarization="V")
    scene.rx_array = rt.PlanarArray(num_rows=1, num_cols=1, pattern="iso", polarization="V")
    scene.add(rt.Transmitter(name="tx", position=mi.Point3f(*tx)))
    for i, r in enumerate(rxs):
        scene.add(rt.Receiver(name=f"rx{i}", position=mi.Point3f(*r)))
    ground_id = None
    for name, obj in scene.objects.items():
        if name == "ground":
            ground_id = obj.object_id
    solver = rt.PathSolver()
    paths = solver(scene, max_depth=a.max_order, los=True, specular_reflection=True,
                   diffuse_reflection=False, refraction=False, diffraction=not a.no_diffraction,
                   edge_diffraction=False, diffraction_lit_region=True, samples_per_src=a.samples,
                   synthetic_array=True)
    ar, ai = paths.a
    ar, ai = np.array(ar)[:, 0, 0, 0, :], np.array(ai)[:, 0, 0, 0, :]
    tau = np.array(paths.tau)
    tau = tau[:, 0, :] if tau.ndim == 3 else tau[:, 0, 0, 0, :]
    valid = np.array(paths.valid)
    valid = valid[:, 0, :] if valid.ndim == 3 else valid[:, 0, 0, 0, :]
    inter = np.array(paths.interactions)
    inter = inter[:, :, 0, :] if inter.ndim == 4 else inter[:, :, 0, 0, 0, :]
    objs = np.array(paths.objects)
    objs = objs[:, :, 0, :] if objs.ndim == 4 else objs[:, :, 0, 0, 0, :]
    out = {}
    for i in range(len(rxs)):
        lst = []
        for p in np.nonzero(valid[i])[0]:
            types = [int(t) for t in inter[:, i, p] if int(t) != 0]
            order = len(types)
            if order == 0:
                kind = "los"
            elif any(t & 8 for t in types):
                kind = "diffraction" if order == 1 else "diffraction+"
            else:
                g = sum(1 for d in range(order) if ground_id is not None and int(objs[d, i, p]) == ground_id)
                kind = "reflection" if g == 0 else ("ground" if g == order else "reflection+ground")
            amp = complex(ar[i, p], ai[i, p])
            gdb = 20 * np.log10(abs(amp)) if abs(amp) > 0 else -300.0
            lst.append((kind, order, float(tau[i, p] * C), float(gdb)))
        out[i] = lst
    return out


def power_db(paths):
    p = sum(10 ** (g / 10) for _, _, _, g in paths)
    return 10 * np.log10(p) if p > 0 else -300.0


def strongest_echo(paths):
    if not paths:
        return None
    first = min(l for _, _, l, _ in paths)
    echoes = [(g, l - first) for _, _, l, g in paths if 1e-3 < l - first <= 100.0]
    if not echoes:
        return None
    g, ex = max(echoes)
    return ex, g


def compare(ours, theirs, rxs, inside=()):
    los_eq, n = 0, len(rxs)
    dl, dg, n_spec, n_match = [], [], 0, 0
    dp_nlos, echo_dl, echo_dg = [], [], []
    diff_dl, diff_dg = [], []
    rows = []
    for i in range(n):
        if i in inside:
            continue
        o, s = ours.get(i, []), theirs.get(i, [])
        lo = any(k == "los" for k, *_ in o)
        ls = any(k == "los" for k, *_ in s)
        los_eq += lo == ls
        spec_s = [p for p in s if p[0] in ("los", "reflection", "ground", "reflection+ground")]
        used = set()
        for k, order, l, g in o:
            if k not in ("los", "reflection", "ground", "reflection+ground"):
                continue
            n_spec += 1
            best = None
            for j, (k2, o2, l2, g2) in enumerate(spec_s):
                if j in used or o2 != order or k2 != k:
                    continue
                if abs(l2 - l) < 0.05 and (best is None or abs(l2 - l) < abs(spec_s[best][2] - l)):
                    best = j
            if best is not None:
                used.add(best)
                n_match += 1
                dl.append(abs(spec_s[best][2] - l))
                dg.append(abs(spec_s[best][3] - g))
        # First-order diffraction matched by length, as the specular paths.
        dif_s = [p for p in s if p[0] == "diffraction"]
        used_d = set()
        for k, order, l, g in o:
            if k != "diffraction":
                continue
            cand = [(abs(p[2] - l), j) for j, p in enumerate(dif_s) if j not in used_d and abs(p[2] - l) < 0.05]
            if cand:
                _, j = min(cand)
                used_d.add(j)
                diff_dl.append(abs(dif_s[j][2] - l))
                diff_dg.append(dif_s[j][3] - g)
        if not lo and not ls:
            dp_nlos.append(abs(power_db(o) - power_db(s)))
        eo, es = strongest_echo(o), strongest_echo(s)
        if eo and es:
            echo_dl.append(abs(eo[0] - es[0]))
            echo_dg.append(abs(eo[1] - es[1]))
        rows.append((i, lo, ls, len(o), len(s), power_db(o), power_db(s), eo, es))
    med = lambda v: float(np.median(v)) if v else float("nan")
    p95 = lambda v: float(np.percentile(v, 95)) if v else float("nan")
    summary = {
        "receivers": n - len(inside),
        "receivers_inside_skipped": len(inside),
        "los_equal": los_eq,
        "specular_ours": n_spec,
        "specular_matched": n_match,
        "specular_sionna": sum(1 for i in range(n) for p in theirs.get(i, []) if p[0] in ("los", "reflection", "ground", "reflection+ground")),
        "match_dl_median_m": med(dl), "match_dl_p95_m": p95(dl), "match_dl_max_m": max(dl) if dl else float("nan"),
        "match_dg_median_db": med(dg), "match_dg_p95_db": p95(dg),
        "nlos_receivers": len(dp_nlos), "nlos_power_diff_median_db": med(dp_nlos),
        "echo_receivers": len(echo_dl), "echo_dl_median_m": med(echo_dl), "echo_dg_median_db": med(echo_dg),
        "paths_ours": sum(len(v) for v in ours.values()), "paths_sionna": sum(len(v) for v in theirs.values()),
        "diffraction_ours": sum(1 for v in ours.values() for p in v if p[0] == "diffraction"),
        "diffraction_matched": len(diff_dl),
        "diffraction_dl_median_m": med(diff_dl),
        "diffraction_dg_median_db": med(diff_dg),
        "diffraction_absdg_median_db": med([abs(x) for x in diff_dg]),
        "diffraction_sionna_first_order": sum(1 for v in theirs.values() for p in v if p[0] == "diffraction"),
        "diffraction_sionna": sum(1 for v in theirs.values() for p in v if p[0].startswith("diffraction")),
    }
    return summary, rows


def main():
    a = parse_args()
    work = a.out or tempfile.mkdtemp(prefix="compare_sionna_")
    os.makedirs(work, exist_ok=True)
    if a.scenario:
        mp, tx, rp = scenario_inputs(a.scenario, work)
    else:
        if a.grid:
            mp, tx, rp = grid_inputs(a, work)
        elif not (a.map and a.tx and a.rx):
            sys.exit("give --scenario, or --map, --tx and --rx (or --grid and --tx-rel)")
        else:
            mp, tx, rp = a.map, a.tx, a.rx
    ours, sc, inside = run_cellnav(a, mp, tx, rp, work)
    rxs = [[float(v) for v in l.split(",")] for l in open(rp).read().splitlines()[1:] if l.strip()]
    txp = [float(v) for v in tx.split(",")]
    xml = build_sionna_scene(sc, work)
    theirs = run_sionna(a, xml, txp, rxs)
    summary, rows = compare(ours, theirs, rxs, inside)
    json.dump({"ours": ours, "sionna": theirs}, open(os.path.join(work, "paths_both.json"), "w"))
    json.dump({"summary": summary, "rows": [list(map(str, r)) for r in rows]}, open(os.path.join(work, "compare.json"), "w"), indent=1)
    print(f"{a.label} " + json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
