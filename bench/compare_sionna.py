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
strongest echo within 100 m after the first path; first-order diffractions matched by length within 1 mm,
nearest pairs first (ties, one point on the coincident edges of touching buildings, counted apart), with
their gain differences. `--dump-diffraction` adds a per-path table of both tracers' wedges (OUT/diffraction.csv)
and the traits of the paths beyond 0.1 dB (docs/replay_channel.md, "The tail, examined").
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
    p.add_argument("--dump-diffraction", action="store_true",
                   help="also write OUT/diffraction.csv: every matched first-order diffraction with both gains, the "
                        "diffraction point, Sionna's wedge (its triangles' faces, buildings, materials, angle, how many "
                        "triangles share the edge) and ours (reconstructed from the scene JSON as the tracer pairs faces), "
                        "and print what the paths with |dG| > 0.1 dB have in common")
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


def build_sionna_scene(sc, work, extent_margin=2000.0, tri_faces=None):
    """One PLY per material (vertices welded at 1 mm so that wedges share edges), plus the ground.
    `tri_faces`, if given, receives for each material the index of the scene face of every triangle."""
    meshes = {}
    allpts = []
    for fi, f in enumerate(sc["faces"]):
        m = sc["materials"][f["material"]]["name"]
        verts, index, tris = meshes.setdefault(m, ([], {}, []))
        for tri in triangulate(f):
            if tri_faces is not None:
                tri_faces.setdefault(m, []).append(fi)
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
    verts = prims = None
    if a.dump_diffraction:
        verts = np.array(paths.vertices)
        verts = verts[:, :, 0, :, :] if verts.ndim == 5 else verts[:, :, 0, 0, 0, :, :]
        prims = np.array(paths.primitives)
        prims = prims[:, :, 0, :] if prims.ndim == 4 else prims[:, :, 0, 0, 0, :]
    out, diffr = {}, []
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
            if kind == "diffraction" and verts is not None:
                diffr.append({"rx": i, "k": len(lst), "p": int(p), "q": [float(v) for v in verts[0, i, p]],
                              "object": int(objs[0, i, p]), "prim": int(prims[0, i, p])})
            lst.append((kind, order, float(tau[i, p] * C), float(gdb)))
        out[i] = lst
    if diffr:
        sionna_wedges(scene, paths, diffr, mi)
    return out, diffr


def sionna_wedges(scene, paths, diffr, mi):
    """Sionna's own wedge of every first-order diffraction, read from its paths buffer (the wedge its candidate
    generator built: the hit triangle's edge, the triangle across it by Mitsuba's directed edges, faces swapped
    so that the transmitter sees the 0-face). Adds the triangles, normals, interior angle, distance of the
    diffraction point from the edge's ends, and how many triangles of the mesh share that edge."""
    buf = paths._paths_buffer
    w = buf.diffracting_wedges
    rx_ind, path_ind = np.array(paths._rx_ind, np.int64), np.array(paths._path_ind, np.int64)
    where = {(int(r), int(k)): b for b, (r, k) in enumerate(zip(rx_ind, path_ind))}
    cols = {f: np.array(getattr(w, f), float) for f in ("prim0", "primn", "length")}
    vec = {f: np.array(getattr(w, f), float).T.reshape(-1, 3) for f in ("o", "e_hat", "n0", "nn")}
    by_id = {o.object_id: (name, o.mi_mesh) for name, o in scene.objects.items()}
    shares = {}
    for d in diffr:
        b = where[(d["rx"], d["p"])]
        d["prim0"], d["primn"] = int(cols["prim0"][b]), int(cols["primn"][b])
        d["edge_len_m"] = float(cols["length"][b])
        for f in vec:
            d[f] = [float(v) for v in vec[f][b]]
        d["interior_deg"] = float(np.degrees(np.arccos(np.clip(-np.dot(vec["n0"][b], vec["nn"][b]), -1, 1))))
        s = float(np.dot(np.array(d["q"]) - vec["o"][b], vec["e_hat"][b]))
        d["end_dist_m"] = min(s, d["edge_len_m"] - s)
        name, mesh = by_id[d["object"]]
        d["mesh"] = name
        if name not in shares:
            V = np.array(mesh.vertex_positions_buffer(), float).reshape(-1, 3)
            F = np.array(mesh.faces_buffer(), np.int64).reshape(-1, 3)
            sh = {}
            for t in F:
                for e in range(3):
                    sh.setdefault(tuple(sorted((int(t[e]), int(t[(e + 1) % 3])))), []).append(int(t[e]))
            shares[name] = (V, F, sh)
        V, F, sh = shares[name]
        d["tri0"], d["trin"] = V[F[d["prim0"]]].tolist(), V[F[d["primn"]]].tolist()
        # The edge of the 0-face triangle that holds the wedge's two ends.
        o, e = np.array(d["o"]), np.array(d["o"]) + d["edge_len_m"] * np.array(d["e_hat"])
        t = F[d["prim0"]]
        best = min(range(3), key=lambda k: min(np.linalg.norm(V[t[k]] - o) + np.linalg.norm(V[t[(k + 1) % 3]] - e),
                                               np.linalg.norm(V[t[k]] - e) + np.linalg.norm(V[t[(k + 1) % 3]] - o)))
        d["edge_shared_by"] = len(sh[tuple(sorted((int(t[best]), int(t[(best + 1) % 3]))))])


def our_segments(sc):
    """Every face's boundary segments keyed by their ends welded at 1 mm, as `channel::scene::find_edges` keys
    them: key -> [(face, a, b)]. A key with exactly two faces whose wedge is convex is one of our edges."""
    seen = {}
    for fi, f in enumerate(sc["faces"]):
        for r in f["rings"]:
            for k in range(len(r)):
                a, b = r[k], r[(k + 1) % len(r)]
                ka, kb = (tuple(int(round(v * 1000)) for v in p) for p in (a, b))
                if ka == kb:
                    continue
                v = seen.setdefault(min(ka, kb) + max(ka, kb), [])
                if not any(g == fi for g, _, _ in v):
                    v.append((fi, np.array(a, float), np.array(b, float)))
    return seen


def _in_face(face, p):
    n = np.array(face["normal"], float)
    ax = [i for i in range(3) if i != int(np.argmax(np.abs(n)))]
    x, y = p[ax[0]], p[ax[1]]
    inside = False
    for r in face["rings"]:
        for i in range(len(r)):
            pi, pj = r[i], r[i - 1]
            if (pi[ax[1]] > y) != (pj[ax[1]] > y):
                xc = pj[ax[0]] + (y - pj[ax[1]]) * (pi[ax[0]] - pj[ax[0]]) / (pi[ax[1]] - pj[ax[1]])
                if x < xc:
                    inside = not inside
    return inside


def _into(face, a, b):
    """Unit vector in `face`, perpendicular to the edge a-b, pointing into the face (probe near the midpoint)."""
    d = (b - a) / np.linalg.norm(b - a)
    t = np.cross(np.array(face["normal"], float), d)
    t /= np.linalg.norm(t)
    mid, h = 0.5 * (a + b), max(1e-3, 1e-4 * np.linalg.norm(b - a))
    if _in_face(face, mid + h * t):
        return t
    if _in_face(face, mid - h * t):
        return -t
    return None


def diffraction_dump(ours, theirs, diffr, sc, tri_faces, tx, rxs, inside, work, tail_db=0.1):
    """Matched first-order diffractions (as `compare` matches them), each with both gains, Sionna's wedge and
    ours, written to WORK/diffraction.csv; prints the counts of what the paths beyond `tail_db` share."""
    segs = our_segments(sc)
    faces = sc["faces"]
    mat = lambda f: sc["materials"][faces[f]["material"]]["name"]
    rec = {(d["rx"], d["k"]): d for d in diffr}
    tx = np.array(tx, float)
    rows = []
    for i in range(len(rxs)):
        if i in inside:
            continue
        o, s = ours.get(i, []), theirs.get(i, [])
        for io, k, tied in match_diffractions(o, s):
            _, _, l, g = o[io]
            p = s[k]
            d = rec[(i, k)]
            q, rx = np.array(d["q"]), np.array(rxs[i], float)
            # Sionna's wedge faces as our faces.
            names = tri_faces[d["mesh"].removeprefix("bld-")] if d["mesh"].startswith("bld-") else None
            sf0 = names[d["prim0"]] if names else -1
            sfn = names[d["primn"]] if names else -1
            # Every boundary segment through q (within 5 mm of its line, inside its span).
            through = []
            for key, v in segs.items():
                f0, a0, b0 = v[0]
                dd = b0 - a0
                L = np.linalg.norm(dd)
                u = dd / L
                t = np.dot(q - a0, u)
                if t < -1e-3 or t > L + 1e-3 or np.linalg.norm(q - a0 - t * u) > 5e-3:
                    continue
                through.append((key, v, min(t, L - t), L))
            ours_e = [(key, v, ed, L) for key, v, ed, L in through if len(v) == 2]
            faces_at = sorted({f for _, v, _, _ in through for f, _, _ in v})
            blds = sorted({faces[f]["building"] for f in faces_at})
            row = {"rx": i, "length_m": l, "g_ours_db": g, "g_sionna_db": p[3], "dg_db": p[3] - g, "tied": tied,
                   "q": "%.3f %.3f %.3f" % tuple(q), "sionna_interior_deg": d["interior_deg"],
                   "sionna_edge_len_m": d["edge_len_m"], "sionna_end_dist_m": d["end_dist_m"],
                   "sionna_edge_shared_by": d["edge_shared_by"], "sionna_f0": sf0, "sionna_fn": sfn,
                   "sionna_b0": faces[sf0]["building"] if sf0 >= 0 else -1,
                   "sionna_bn": faces[sfn]["building"] if sfn >= 0 else -1,
                   "sionna_mat0": mat(sf0) if sf0 >= 0 else "", "sionna_matn": mat(sfn) if sfn >= 0 else "",
                   "faces_at_q": len(faces_at), "buildings_at_q": len(blds),
                   "segments_at_q": len(through), "our_edges_at_q": len(ours_e)}
            # How far Sionna's triangle normals are from the normals of the faces they belong to (a sliver
            # triangle of a nearly planar face can tilt).
            for tag, sf, nv in (("0", sf0, d["n0"]), ("n", sfn, d["nn"])):
                if sf >= 0:
                    c = abs(np.dot(np.array(faces[sf]["normal"], float), np.array(nv)))
                    row[f"sionna_n{tag}_tilt_deg"] = float(np.degrees(np.arccos(min(1.0, c))))
            if ours_e:
                # The one of our edges through q whose faces Sionna's wedge uses, else the first.
                pick = next((e for e in ours_e if {f for f, _, _ in e[1]} == {sf0, sfn}), ours_e[0])
                key, v, ed, L = pick
                (f0, a0, b0), (f1, _, _) = v
                n0, nn = np.array(faces[f0]["normal"], float), np.array(faces[f1]["normal"], float)
                t0, tn = _into(faces[f0], a0, b0), _into(faces[f1], a0, b0)
                row.update({"our_f0": f0, "our_fn": f1, "our_b0": faces[f0]["building"],
                            "our_bn": faces[f1]["building"], "our_mat0": mat(f0), "our_matn": mat(f1),
                            "our_edge_len_m": L, "our_end_dist_m": ed,
                            "same_faces": {f0, f1} == {sf0, sfn}})
                if t0 is not None and tn is not None:
                    ang = np.arctan2(np.dot(tn, n0), np.dot(tn, t0)) % (2 * np.pi)
                    row["our_exterior_deg"] = float(np.degrees(ang))
                    e = (b0 - a0) / np.linalg.norm(b0 - a0)

                    def phi(x):
                        w = x - q
                        w = w - e * np.dot(w, e)
                        return float(np.degrees(np.arctan2(np.dot(w, n0), np.dot(w, t0)) % (2 * np.pi)))

                    pp, pr = phi(tx), phi(rx)
                    nd = float(np.degrees(ang))
                    # The face the transmitter lights is the 0-face (as Sionna labels it).
                    lit = pp if pp < 180 else nd - pp
                    # Distances (deg) to the shadow boundary and the two reflection boundaries.
                    row.update({"phi_tx_deg": pp, "phi_rx_deg": pr, "to_sb_deg": abs(pr - (180 + pp)),
                                "to_rb0_deg": abs(pr - (180 - pp)), "to_rbn_deg": abs(pr - (2 * nd - 180 - pp)),
                                "n_face_lit": nd <= 180 + lit})
            rows.append(row)
    cols = []
    for r in rows:
        cols += [c for c in r if c not in cols]
    with open(os.path.join(work, "diffraction.csv"), "w") as f:
        f.write(",".join(cols) + "\n")
        for r in rows:
            f.write(",".join(str(r.get(c, "")) for c in cols) + "\n")
    return rows


def tail_summary(rows, tail_db=0.1):
    """How often each trait occurs among the matched diffractions beyond `tail_db` and among the rest."""
    traits = {
        "sionna_wedge_not_our_faces": lambda r: r.get("same_faces") is not True,
        "several_buildings_at_q": lambda r: r["buildings_at_q"] > 1,
        "sionna_edge_shared_by_more_than_2": lambda r: r["sionna_edge_shared_by"] > 2,
        "sionna_faces_two_buildings": lambda r: r["sionna_b0"] != r["sionna_bn"],
        "sionna_edge_shorter_than_ours": lambda r: "our_edge_len_m" in r and r["sionna_edge_len_m"] < r["our_edge_len_m"] - 0.01,
        "within_1m_of_an_edge_end": lambda r: min(r["sionna_end_dist_m"], r.get("our_end_dist_m", 1e9)) < 1.0,
        "within_2deg_of_a_boundary": lambda r: min(r.get("to_sb_deg", 1e9), r.get("to_rb0_deg", 1e9), r.get("to_rbn_deg", 1e9)) < 2.0,
        "n_face_lit": lambda r: r.get("n_face_lit") is True,
        "faces_of_two_materials": lambda r: r["sionna_mat0"] != r["sionna_matn"],
        "right_angle_wedge": lambda r: abs(r["sionna_interior_deg"] - 90) < 1,
    }
    tail = [r for r in rows if abs(r["dg_db"]) > tail_db]
    rest = [r for r in rows if abs(r["dg_db"]) <= tail_db]
    out = {"matched": len(rows), f"beyond_{tail_db}_db": len(tail)}
    for k, f in traits.items():
        out[k] = f"{sum(1 for r in tail if f(r))} of {len(tail)} / {sum(1 for r in rest if f(r))} of {len(rest)}"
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


# A diffraction is matched when the lengths agree within this, metres: Sionna's float32 lengths of the same
# path are within 0.1 mm at 300 m (all of Brussels' 528, 380 of Munich's 390 at 1e7 rays), while diffractions
# on distinct edges differ by a centimetre or more (the 5 cm of the specular matching paired such paths).
DIFF_MATCH_M = 1e-3
# Candidates whose length differences are within this of the nearest pair's are tied, metres: the same
# diffraction point on coincident edges (the corner line or roof line two touching buildings share, each
# building its own wedge there), which length cannot tell apart (a few float32 ulps at 300 m).
TIE_M = 2e-4


def match_diffractions(o, s):
    """First-order diffractions of one receiver matched by length (within DIFF_MATCH_M, nearest pairs first,
    each path once): [(index in o, index in s, tied)]. Where the nearest pair is tied with others sharing one
    of its paths (within TIE_M: one point on coincident edges, of which one tracer may trace only one), the
    tied pair nearest in gain is taken and flagged `tied`, for the summary to count apart."""
    od = [k for k, p in enumerate(o) if p[0] == "diffraction"]
    sd = [k for k, p in enumerate(s) if p[0] == "diffraction"]
    pairs = sorted((abs(s[js][2] - o[io][2]), io, js) for io in od for js in sd
                   if abs(s[js][2] - o[io][2]) < DIFF_MATCH_M)
    used_o, used_s, out = set(), set(), []
    for dl, io, js in pairs:
        if io in used_o or js in used_s:
            continue
        ties = [(i2, j2) for d2, i2, j2 in pairs if (i2 == io or j2 == js) and i2 not in used_o
                and j2 not in used_s and d2 - dl < TIE_M]
        bo, bs = min(ties, key=lambda t: abs(s[t[1]][3] - o[t[0]][3]))
        used_o.add(bo)
        used_s.add(bs)
        out.append((bo, bs, len(ties) > 1))
    return out


def compare(ours, theirs, rxs, inside=()):
    los_eq, n = 0, len(rxs)
    dl, dg, n_spec, n_match = [], [], 0, 0
    dp_nlos, echo_dl, echo_dg = [], [], []
    diff_dl, diff_dg, diff_tied = [], [], []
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
        for io, js, tied in match_diffractions(o, s):
            diff_dl.append(abs(s[js][2] - o[io][2]))
            diff_dg.append(s[js][3] - o[io][3])
            diff_tied.append(tied)
        if not lo and not ls:
            dp_nlos.append(abs(power_db(o) - power_db(s)))
        eo, es = strongest_echo(o), strongest_echo(s)
        if eo and es:
            echo_dl.append(abs(eo[0] - es[0]))
            echo_dg.append(abs(eo[1] - es[1]))
        rows.append((i, lo, ls, len(o), len(s), power_db(o), power_db(s), eo, es))
    med = lambda v: float(np.median(v)) if v else float("nan")
    p95 = lambda v: float(np.percentile(v, 95)) if v else float("nan")
    p90 = lambda v: float(np.percentile(v, 90)) if v else float("nan")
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
        "diffraction_absdg_p90_db": p90([abs(x) for x in diff_dg]),
        "diffraction_absdg_p95_db": p95([abs(x) for x in diff_dg]),
        "diffraction_beyond_0.1_db": sum(1 for x in diff_dg if abs(x) > 0.1),
        "diffraction_tied": sum(diff_tied),
        "diffraction_untied_absdg_p95_db": p95([abs(x) for x, t in zip(diff_dg, diff_tied) if not t]),
        "diffraction_untied_beyond_0.1_db": sum(1 for x, t in zip(diff_dg, diff_tied) if not t and abs(x) > 0.1),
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
    tri_faces = {}
    xml = build_sionna_scene(sc, work, tri_faces=tri_faces)
    theirs, diffr = run_sionna(a, xml, txp, rxs)
    summary, rows = compare(ours, theirs, rxs, inside)
    if a.dump_diffraction:
        json.dump({"diffr": diffr, "tri_faces": tri_faces}, open(os.path.join(work, "sionna_diffraction.json"), "w"))
        drows = diffraction_dump(ours, theirs, diffr, sc, tri_faces, txp, rxs, inside, work)
        summary["diffraction_dump"] = os.path.join(work, "diffraction.csv")
        summary["diffraction_tail"] = tail_summary(drows)
    json.dump({"ours": ours, "sionna": theirs}, open(os.path.join(work, "paths_both.json"), "w"))
    json.dump({"summary": summary, "rows": [list(map(str, r)) for r in rows]}, open(os.path.join(work, "compare.json"), "w"), indent=1)
    print(f"{a.label} " + json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
