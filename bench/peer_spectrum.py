#!/usr/bin/env python3
"""Peer baseline for `shapecorr spectrum`: scipy eigsh on libigl's matrices.

Usage: peer_spectrum.py MESH K OUT.json
L = -igl.cotmatrix (weak form, PSD), M = igl.massmatrix(VORONOI);
scipy.sparse.linalg.eigsh(L, K, M, sigma=-1e-8). Writes eigenvalues and timings.
"""
import json
import sys
import time

import igl
import numpy as np
import scipy
import scipy.sparse.linalg as sla


def main():
    path, k, out = sys.argv[1], int(sys.argv[2]), sys.argv[3]
    t0 = time.perf_counter()
    v, f = igl.read_triangle_mesh(path)
    v = np.asarray(v, dtype=np.float64)
    f = np.asarray(f, dtype=np.int64)
    t1 = time.perf_counter()
    L = -igl.cotmatrix(v, f)
    M = igl.massmatrix(v, f, igl.MASSMATRIX_TYPE_VORONOI)
    t2 = time.perf_counter()
    vals, vecs = sla.eigsh(L.tocsc(), k, M.tocsc(), sigma=-1e-8)
    t3 = time.perf_counter()
    order = np.argsort(vals)
    vals = vals[order]
    vecs = vecs[:, order]
    r = L @ vecs - (M @ vecs) * vals
    mv = M @ vecs
    lam = np.maximum(np.abs(vals), vals[vals > 1e-12 * vals.max()].min() if np.any(vals > 1e-12 * vals.max()) else 1.0)
    res = np.linalg.norm(r, axis=0) / (np.linalg.norm(mv, axis=0) * lam)
    json.dump({
        "mesh": path, "vertices": int(v.shape[0]), "k": k,
        "eigenvalues": vals.tolist(),
        "max_residual": float(res.max()),
        "seconds_eigsh": t3 - t2,
        "seconds_total": t3 - t0,
        "scipy": scipy.__version__,
    }, open(out, "w"))


if __name__ == "__main__":
    main()
