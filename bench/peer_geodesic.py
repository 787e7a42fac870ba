#!/usr/bin/env python3
"""Peer side of bench/geodesic.py (runs in the peers' venv).

peer_geodesic.py exact MESH SOURCES OUT.npy      libigl exact geodesics, one row per source
peer_geodesic.py fmm MESH SOURCES OUT.npy        potpourri3d fast marching, one row per source
peer_geodesic.py heat MESH SOURCES OUT.npy       potpourri3d heat method, one row per source
peer_geodesic.py matrix MESH SAMPLES.txt         potpourri3d fast marching distance matrix
                                                 between the samples; prints its seconds
SOURCES: comma-separated 0-based vertices. Prints the seconds of the distance computations.
"""
import sys
import time

import numpy as np


def main():
    mode, mesh = sys.argv[1], sys.argv[2]
    import potpourri3d as pp3d
    V, F = pp3d.read_mesh(mesh)
    if mode == "matrix":
        samples = [int(x) for x in open(sys.argv[3]).read().split()]
        t = time.perf_counter()
        solver = pp3d.MeshFastMarchingDistanceSolver(V, F)
        D = np.array([solver.compute_distance([[(s, [])]])[samples] for s in samples])
        print(f"seconds {time.perf_counter() - t:.3f}")
        return
    sources = [int(x) for x in sys.argv[3].split(",")]
    out = sys.argv[4]
    t = time.perf_counter()
    if mode == "exact":
        import igl
        Fi = np.asarray(F, dtype=np.int64)
        allv = np.arange(V.shape[0], dtype=np.int64)
        rows = [igl.exact_geodesic(V, Fi, np.array([s], dtype=np.int64), np.array([], dtype=np.int64), allv,
                                   np.array([], dtype=np.int64)) for s in sources]
    elif mode == "fmm":
        solver = pp3d.MeshFastMarchingDistanceSolver(V, F)
        rows = [solver.compute_distance([[(s, [])]]) for s in sources]
    elif mode == "heat":
        solver = pp3d.MeshHeatMethodDistanceSolver(V, F)
        rows = [solver.compute_distance(s) for s in sources]
    else:
        raise SystemExit(f"unknown mode {mode}")
    D = np.array(rows, dtype=np.float64)
    np.save(out, D)
    print(f"seconds {time.perf_counter() - t:.3f}")


if __name__ == "__main__":
    main()
