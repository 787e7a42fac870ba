#!/usr/bin/env python3
"""Peer side of bench/descriptors.py (runs in the peers' venv).

peer_descriptors.py hks MESH K TIMES OUT.npy     HKS (unscaled) at TIMES (comma separated) from
                                                 scipy eigsh eigenpairs of libigl's cotan L and
                                                 Voronoi M
peer_descriptors.py wks EVALS.json EVECS.npy NUM_E OUT.npy
                                                 pyFM's auto_WKS (scaled) on the given eigenpairs
"""
import json
import sys

import numpy as np


def main():
    mode = sys.argv[1]
    if mode == "hks":
        import igl
        import scipy.sparse.linalg as sla
        mesh, k, times, out = sys.argv[2], int(sys.argv[3]), [float(t) for t in sys.argv[4].split(",")], sys.argv[5]
        v, f = igl.read_triangle_mesh(mesh)
        L = -igl.cotmatrix(v, f)
        M = igl.massmatrix(v, f, igl.MASSMATRIX_TYPE_VORONOI)
        vals, vecs = sla.eigsh(L.tocsc(), k, M.tocsc(), sigma=-1e-8)
        order = np.argsort(vals)
        vals, vecs = vals[order], vecs[:, order]
        coefs = np.exp(-np.outer(times, vals))
        np.save(out, np.einsum("tk,nk->nt", coefs, vecs ** 2))
    elif mode == "wks":
        from pyFM.signatures.WKS_functions import auto_WKS
        evals = np.array(json.load(open(sys.argv[2]))["eigenvalues"])
        evecs = np.load(sys.argv[3])
        np.save(sys.argv[5], auto_WKS(evals, evecs, int(sys.argv[4]), scaled=True))
    else:
        raise SystemExit(f"unknown mode {mode}")


if __name__ == "__main__":
    main()
