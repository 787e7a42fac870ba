#!/usr/bin/env python3
"""Benchmark of the sparse matching (`shapecorr match --sparse`) with the standard protocol.

Usage: bench/match.py [--data DIR] [--python VENV_PYTHON] [--dataset tosca|faust|both]
                      [--limit N] [--pipeline] [-- extra shapecorr match arguments]

`--sparse` finishes the matches through a light dense stage by default (see the README, "How
`--sparse` finishes its matches"); pass `-- --sparse-refine spectral` for the sparse stage alone.
With --pipeline, the whole pipeline runs (`shapecorr match` without --sparse), whose first
sparse candidate is the dense map at 64 farthest points of A (see the README, "Refined sparse
candidate"); the times are then those of the whole pipeline.

For each test pair (TOSCA_r: test_pairs.txt; FAUST_r: all pairs of tr_reg_080..099), each
sparse match (vertex i of A -> vertex j of B) is scored against the ground truth: the .vts row
k whose A vertex is i (or, if i is in no row, the row of the nearest such vertex in space) gives
the true point B.vts[k]; the error is the fast-marching geodesic distance on B between j and it,
divided by sqrt(area of B). With symmetric credit, the minimum against B.sym.vts[k].
Reported per class: mean error x100 and the share within 0.05 and 0.25, direct and with
symmetric credit, for the top candidate and for the orientation-preserving one, plus time per pair.
"""
import argparse
import itertools
import json
import os
import subprocess
import sys
import tempfile
import time

from common import ROOT, build, numpy_or_reexec, peers_python


def read_off(path):
    t = open(path).read().split()
    assert t[0] == "OFF"
    nv = int(t[1])
    return [[float(x) for x in t[4 + 3 * i:7 + 3 * i]] for i in range(nv)]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=os.path.join(ROOT, "..", "shared", "data"))
    ap.add_argument("--python", default=None)
    ap.add_argument("--dataset", default="both")
    ap.add_argument("--limit", type=int, default=0, help="at most N pairs per dataset, evenly spread (0: all)")
    ap.add_argument("--json", default=None, help="write every candidate's scores per pair to this file")
    ap.add_argument("--only", default=None, help="comma-separated A-B pairs to run (others skipped)")
    ap.add_argument("--pipeline", action="store_true", help="run the whole pipeline (no --sparse): the dense-refined candidate first")
    ap.add_argument("extra", nargs="*")
    a = ap.parse_args()
    py = peers_python(a.python)
    np = numpy_or_reexec(py, __file__)
    exe = build()
    sets = []
    tosca = os.path.join(a.data, "TOSCA_Isometric_5k")
    faust = os.path.join(a.data, "FAUST_5k")
    if a.dataset in ("tosca", "both"):
        if not os.path.isdir(tosca):
            sys.exit(f"data absent: {tosca}")
        pairs = [l.split() for l in open(os.path.join(tosca, "test_pairs.txt")) if l.strip()]
        sets.append(("TOSCA_r", tosca, pairs))
    if a.dataset in ("faust", "both"):
        if not os.path.isdir(faust):
            sys.exit(f"data absent: {faust}")
        names = [f"tr_reg_{i:03d}" for i in range(80, 100)]
        sets.append(("FAUST_r", faust, [list(p) for p in itertools.combinations(names, 2)]))
    tmp = tempfile.mkdtemp(prefix="shapecorr-match-")
    records = []
    print("| dataset | class | pairs | candidate | mean x100 | <=0.05 | <=0.25 | mean x100 (sym) | <=0.05 (sym) | <=0.25 (sym) | s/pair |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for name, root, pairs in sets:
        if a.limit and len(pairs) > a.limit:
            stride = len(pairs) / a.limit
            pairs = [pairs[int(i * stride)] for i in range(a.limit)]
        vdir = os.path.join(root, "vtx_5k") if os.path.isdir(os.path.join(root, "vtx_5k")) else root
        cdir = os.path.join(vdir, "corres")
        stats = {}
        if a.only:
            wanted = set(a.only.split(","))
            pairs = [p for p in pairs if f"{p[0]}-{p[1]}" in wanted]
        for x, y in pairs:
            out = os.path.join(tmp, f"{x}-{y}")
            t = time.perf_counter()
            subprocess.run([exe, "match", os.path.join(vdir, f"{x}.off"), os.path.join(vdir, f"{y}.off"), "--out", out,
                            "--quiet", "--force"] + ([] if a.pipeline else ["--sparse"]) + a.extra, check=True)
            secs = time.perf_counter() - t
            cands = json.load(open(os.path.join(out, "candidates.json")))
            va = np.array(read_off(os.path.join(vdir, f"{x}.off")))
            gta = np.loadtxt(os.path.join(cdir, f"{x}.vts"), dtype=int) - 1
            gtb = np.loadtxt(os.path.join(cdir, f"{y}.vts"), dtype=int) - 1
            symb = np.loadtxt(os.path.join(cdir, f"{y}.sym.vts"), dtype=int) - 1
            info = json.loads(subprocess.run([exe, "info", os.path.join(vdir, f"{y}.off"), "--json"], check=True,
                                             capture_output=True, text=True).stdout)
            sq = np.sqrt(info["area"])
            pres = [r for r, c in enumerate(cands) if c["orientation"] == "preserving"]
            chosen = {"top": 0, "preserving": pres[0] if pres else 0}
            scored = []
            for r, c in enumerate(cands):
                pts = np.array(c["pairs"])
                # Ground-truth row of each A vertex: exact, or that of the nearest A vertex in a row.
                rows = []
                for i in pts[:, 0]:
                    k = np.flatnonzero(gta == i)
                    if len(k) == 0:
                        k = [int(np.argmin(np.sum((va[gta] - va[i]) ** 2, axis=1)))]
                    rows.append(k[0])
                src = ",".join(str(j) for j in pts[:, 1])
                dpath = os.path.join(out, f"d_{r}.npy")
                subprocess.run([exe, "geodesic", os.path.join(vdir, f"{y}.off"), "--source", src, "--each", "--out",
                                dpath], check=True)
                D = np.load(dpath)
                direct = np.array([D[s, gtb[q]] for s, q in enumerate(rows)]) / sq
                reflected = np.array([D[s, symb[q]] for s, q in enumerate(rows)]) / sq
                scored.append((direct, np.minimum(direct, reflected), reflected))
            records.append({"dataset": name, "a": x, "b": y, "seconds": secs, "candidates": [
                {"rank": r + 1, "orientation": c["orientation"], "orientation_agreement": c.get("orientation_agreement"),
                 "spectral_start": c.get("spectral_start"), "cost": c.get("cost"), "res": c.get("descriptor_residual"),
                 "dense_refined": c.get("dense_refined"), "points": len(c["pairs"]),
                 "direct": float(100 * scored[r][0].mean()), "sym": float(100 * scored[r][1].mean()),
                 "reflected": float(100 * scored[r][2].mean())} for r, c in enumerate(cands)]})
            for label, r in chosen.items():
                direct, sym, _ = scored[r]
                cls = x.rstrip("0123456789") if name == "TOSCA_r" else "human"
                for key in [(cls, label), ("all", label)]:
                    e = stats.setdefault(key, {"d": [], "s": [], "t": []})
                    e["d"].append(direct)
                    e["s"].append(sym)
                    e["t"].append(secs)
        for (cls, label), e in sorted(stats.items(), key=lambda kv: (kv[0][0] == "all", kv[0])):
            d, s = np.concatenate(e["d"]), np.concatenate(e["s"])
            print(f"| {name} | {cls} | {len(e['t'])} | {label} | {100 * d.mean():.2f} | {100 * np.mean(d <= 0.05):.0f}% | "
                  f"{100 * np.mean(d <= 0.25):.0f}% | {100 * s.mean():.2f} | {100 * np.mean(s <= 0.05):.0f}% | "
                  f"{100 * np.mean(s <= 0.25):.0f}% | {np.mean(e['t']):.2f} |")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(records, f, indent=1)


if __name__ == "__main__":
    main()
