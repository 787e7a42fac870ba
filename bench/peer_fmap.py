#!/usr/bin/env python3
"""pyFM's quickstart pipeline (PyPI `pyfmaps`) as the dense-map peer: WKS descriptors, K=30,
orientation term w_orient=1, then ZoomOut 16 x 5. Writes a map from A to B as map.txt (line i:
the 0-based vertex of B matched to vertex i of A), the same format as `shapecorr match`.

pyFM's `get_p2p` maps mesh2 to mesh1, so mesh1 = B and mesh2 = A here.

Usage (under the peers' Python): peer_fmap.py A.off B.off OUT_MAP.txt  -> prints seconds as JSON
"""
import json
import sys
import time

import numpy as np
from pyFM.functional import FunctionalMapping
from pyFM.mesh import TriMesh


def pyfm_map(a, b):
    """pyFM's quickstart pipeline; returns the map from A to B (for each vertex of A, 0-based)."""
    load = TriMesh.load if hasattr(TriMesh, "load") else TriMesh
    mesh1 = load(b, area_normalize=True, center=False)
    mesh2 = load(a, area_normalize=True, center=False)
    model = FunctionalMapping(mesh1, mesh2)
    model.preprocess(n_descr=100, descr_type="WKS", subsample_step=5, k_process=200)
    model.fit(K=(30, 30), w_descr=1e0, w_lap=1e-2, w_dcomm=1e-1, w_orient=1, orient_reversing=False, optinit="zeros")
    fm = model.zoomout_refine(nit=16, step=5)
    return model.get_p2p(FM=fm, n_jobs=1)


def main():
    a, b, out = sys.argv[1:4]
    t = time.perf_counter()
    p2p_21 = pyfm_map(a, b)
    secs = time.perf_counter() - t
    np.savetxt(out, p2p_21.astype(int), fmt="%d")
    print(json.dumps({"seconds": secs}))


if __name__ == "__main__":
    main()
