#!/usr/bin/env python3
"""Benchmark of geodesic distances: accuracy against libigl's exact geodesics, speed against
potpourri3d (geometry-central), in one run.

Usage: bench/geodesic.py [--data DIR] [--python VENV_PYTHON] [--sources 200] [--samples 1000]

Accuracy: from 4 fixed sources (vertices 0, V/4, V/2, 3V/4), the mean relative error over the
vertices farther than 5% of the largest exact distance, on TOSCA_cat_fullres/cat0.off and
TOSCA_Isometric_5k/vtx_5k/cat0.off. Speed: `shapecorr geodesic --each` from --sources sources
on the 28k cat as a whole process, against a script doing the same with potpourri3d's fast
marching; and the distance matrix between --samples FPS samples of the 28k cat.
"""
import argparse
import os
import subprocess
import sys
import tempfile
import time

from common import ROOT, build, numpy_or_reexec, peers_python


def timed(cmd):
    t = time.perf_counter()
    r = subprocess.run(cmd, check=True, capture_output=True, text=True)
    return time.perf_counter() - t, r


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=os.path.join(ROOT, "..", "shared", "data"))
    ap.add_argument("--python", default=None)
    ap.add_argument("--sources", type=int, default=200)
    ap.add_argument("--samples", type=int, default=1000)
    a = ap.parse_args()
    cat28 = os.path.join(a.data, "TOSCA_cat_fullres", "cat0.off")
    cat5 = os.path.join(a.data, "TOSCA_Isometric_5k", "vtx_5k", "cat0.off")
    if not (os.path.exists(cat28) and os.path.exists(cat5)):
        sys.exit(f"data absent: this benchmark needs {cat28} and {cat5} (pass --data DIR)")
    py = peers_python(a.python)
    peer = os.path.join(ROOT, "bench", "peer_geodesic.py")
    exe = build()
    np = numpy_or_reexec(py, __file__)
    tmp = tempfile.mkdtemp(prefix="shapecorr-geo-")

    print("## Accuracy (mean relative error, vertices beyond 5% of the largest distance)")
    print("| mesh | vertices | shapecorr fmm | shapecorr heat | potpourri3d fmm | potpourri3d heat |")
    print("|---|---|---|---|---|---|")
    for name, mesh in [("TOSCA cat0 (full)", cat28), ("TOSCA_r cat0 (5k)", cat5)]:
        nv = int(open(mesh).read().split()[1])
        src = ",".join(str(i * nv // 4) for i in range(4))
        paths = {k: os.path.join(tmp, f"{k}.npy") for k in ["exact", "ours_fmm", "ours_heat", "pp_fmm", "pp_heat"]}
        subprocess.run([py, peer, "exact", mesh, src, paths["exact"]], check=True, capture_output=True)
        subprocess.run([py, peer, "fmm", mesh, src, paths["pp_fmm"]], check=True, capture_output=True)
        subprocess.run([py, peer, "heat", mesh, src, paths["pp_heat"]], check=True, capture_output=True)
        subprocess.run([exe, "geodesic", mesh, "--source", src, "--each", "--out", paths["ours_fmm"]], check=True)
        subprocess.run([exe, "geodesic", mesh, "--source", src, "--each", "--method", "heat", "--out",
                        paths["ours_heat"]], check=True)
        ex = np.load(paths["exact"])
        errs = []
        for k in ["ours_fmm", "ours_heat", "pp_fmm", "pp_heat"]:
            d = np.load(paths[k])
            e = []
            for r in range(ex.shape[0]):
                mask = ex[r] > 0.05 * ex[r].max()
                e.append(np.mean(np.abs(d[r][mask] - ex[r][mask]) / ex[r][mask]))
            errs.append(100 * float(np.mean(e)))
        print(f"| {name} | {nv} | {errs[0]:.2f}% | {errs[1]:.2f}% | {errs[2]:.2f}% | {errs[3]:.2f}% |")

    print()
    print(f"## Speed on the 28k cat")
    nv = int(open(cat28).read().split()[1])
    src = ",".join(str(i * nv // a.sources) for i in range(a.sources))
    t_ours, _ = timed([exe, "geodesic", cat28, "--source", src, "--each", "--out", os.path.join(tmp, "o.npy")])
    t_peer, r = timed([py, peer, "fmm", cat28, src, os.path.join(tmp, "p.npy")])
    print("| task | shapecorr (s) | potpourri3d fmm (s) | ratio |")
    print("|---|---|---|---|")
    print(f"| geodesic --each, {a.sources} sources, whole process | {t_ours:.2f} | {t_peer:.2f} | {t_ours / t_peer:.2f} |")
    samples = os.path.join(tmp, "samples.txt")
    t_s, r = timed([exe, "sample", cat28, "-n", str(a.samples), "--out", samples, "--matrix",
                    os.path.join(tmp, "D.npy"), "--timings"])
    fps_s = float(r.stderr.split("fps_seconds ")[1].split()[0])
    mat_s = float(r.stderr.split("matrix_seconds ")[1].split()[0])
    _, r = timed([py, peer, "matrix", cat28, samples])
    peer_mat = float(r.stdout.split("seconds ")[1].split()[0])
    print(f"| distance matrix between {a.samples} FPS samples | {mat_s:.2f} | {peer_mat:.2f} | {mat_s / peer_mat:.2f} |")
    print(f"| (farthest point sampling of {a.samples} points, shapecorr) | {fps_s:.2f} | | |")


if __name__ == "__main__":
    main()
