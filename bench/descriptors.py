#!/usr/bin/env python3
"""Benchmark of the descriptors against peers, and of the sign sequences on TOSCA.

Usage: bench/descriptors.py [--data DIR] [--python VENV_PYTHON] [--k 100] [--sign-k 30]

1. HKS (unscaled) at 8 explicit times from `shapecorr descriptors --kind hks`, against HKS
   built from scipy's eigsh eigenpairs of libigl's cotan L and Voronoi M (same operator);
   the largest relative difference per entry.
2. WKS from `shapecorr descriptors --kind wks` against pyFM's auto_WKS on shapecorr's own
   eigenpairs (`shapecorr spectrum --vectors`, the same deterministic solve).
3. Sign sequences (`shapecorr signs`) on all TOSCA_r test pairs: the true sequence is read from
   the ground truth (the sign of sum_k phi_i^A(a_k) phi_i^B(b_k) over the .vts rows); reported:
   the share of pairs whose true sequence is the first candidate, and among the two best.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

from common import ROOT, build, numpy_or_reexec, peers_python


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=os.path.join(ROOT, "..", "shared", "data"))
    ap.add_argument("--python", default=None)
    ap.add_argument("--k", type=int, default=100)
    ap.add_argument("--sign-k", type=int, default=30)
    ap.add_argument("--sign-count", type=int, default=8, help="eigenfunctions examined by shapecorr signs")
    a = ap.parse_args()
    tosca = os.path.join(a.data, "TOSCA_Isometric_5k")
    if not os.path.isdir(tosca):
        sys.exit(f"data absent: this benchmark needs {tosca} (pass --data DIR)")
    py = peers_python(a.python)
    np = numpy_or_reexec(py, __file__)
    exe = build()
    peer = os.path.join(ROOT, "bench", "peer_descriptors.py")
    tmp = tempfile.mkdtemp(prefix="shapecorr-desc-")
    mesh = os.path.join(tosca, "vtx_5k", "cat0.off")

    spec = os.path.join(tmp, "spec.json")
    vecs = os.path.join(tmp, "vecs.npy")
    subprocess.run([exe, "spectrum", mesh, "-k", str(a.k), "--out", spec, "--vectors", vecs], check=True)
    vals = json.load(open(spec))["eigenvalues"]
    lmax, l1 = max(vals), min(v for v in vals if v > 1e-8 * max(vals))
    times = np.geomspace(4 * np.log(10) / lmax, 4 * np.log(10) / l1, 8)
    tstr = ",".join(repr(float(t)) for t in times)
    ours = os.path.join(tmp, "hks.npy")
    ref = os.path.join(tmp, "hks_ref.npy")
    subprocess.run([exe, "descriptors", mesh, "--kind", "hks", "-k", str(a.k), "--times", tstr, "--no-scale",
                    "--out", ours], check=True)
    subprocess.run([py, peer, "hks", mesh, str(a.k), tstr, ref], check=True)
    h, r = np.load(ours), np.load(ref)
    print("| check | mesh | k | largest relative difference per entry |")
    print("|---|---|---|---|")
    print(f"| HKS vs scipy eigsh reference, 8 times | TOSCA_r cat0 | {a.k} | {np.max(np.abs(h - r) / np.abs(r)):.1e} |")
    ours = os.path.join(tmp, "wks.npy")
    ref = os.path.join(tmp, "wks_ref.npy")
    subprocess.run([exe, "descriptors", mesh, "--kind", "wks", "-k", str(a.k), "--count", "16", "--out", ours],
                   check=True)
    subprocess.run([py, peer, "wks", spec, vecs, "16", ref], check=True)
    w, r = np.load(ours), np.load(ref)
    print(f"| WKS vs pyFM auto_WKS, same eigenpairs, 16 energies | TOSCA_r cat0 | {a.k} | "
          f"{np.max(np.abs(w - r) / np.abs(r)):.1e} |")

    # Sign sequences on all test pairs.
    pairs = [l.split() for l in open(os.path.join(tosca, "test_pairs.txt")) if l.strip()]
    shapes = sorted({s for p in pairs for s in p})
    phi = {}
    for s in shapes:
        out = os.path.join(tmp, f"{s}.npy")
        subprocess.run([exe, "spectrum", os.path.join(tosca, "vtx_5k", f"{s}.off"), "-k", str(a.sign_k), "--out",
                        os.path.join(tmp, f"{s}.json"), "--vectors", out], check=True)
        phi[s] = np.load(out)
    gt = {s: np.loadtxt(os.path.join(tosca, "vtx_5k", "corres", f"{s}.vts"), dtype=int) - 1 for s in shapes}
    first = top2 = 0
    per_class = {}
    for x, y in pairs:
        r = json.loads(subprocess.run([exe, "signs", os.path.join(tosca, "vtx_5k", f"{x}.off"),
                                       os.path.join(tosca, "vtx_5k", f"{y}.off"), "-k", str(a.sign_k),
                                       "--count", str(a.sign_count)],
                                      check=True, capture_output=True, text=True).stdout)
        used = r["eigenfunctions"]
        truth = [int(np.sign(np.sum(phi[x][gt[x], i] * phi[y][gt[y], i]))) for i in used]
        c = [cand["signs"] for cand in r["candidates"]]
        hit1 = len(c) > 0 and c[0] == truth
        hit2 = hit1 or (len(c) > 1 and c[1] == truth)
        first += hit1
        top2 += hit2
        cls = x.rstrip("0123456789")
        p = per_class.setdefault(cls, [0, 0, 0])
        p[0] += 1
        p[1] += hit1
        p[2] += hit2
    print()
    print(f"| sign sequences, TOSCA_r test pairs (k = {a.sign_k}, count = {a.sign_count}) | pairs | true sequence first | among the two best |")
    print("|---|---|---|---|")
    for cls, (n, h1, h2) in sorted(per_class.items()):
        print(f"| {cls} | {n} | {100 * h1 / n:.0f}% | {100 * h2 / n:.0f}% |")
    print(f"| all | {len(pairs)} | {100 * first / len(pairs):.0f}% | {100 * top2 / len(pairs):.0f}% |")


if __name__ == "__main__":
    main()
