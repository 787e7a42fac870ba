#!/usr/bin/env python3
"""How far intrinsic measures can take a right map: our dense map against the ground truth.

Usage:
    bench/intrinsic_limits.py [--dataset ../shared/data/TOSCA_Isometric_5k] [--python PY]
                              [--smooth] A B [A B ...]

For each pair A -> B (names of meshes in DATASET/vtx_5k, ground truth in vtx_5k/corres), runs
`shapecorr match A B` (default options) and builds the ground-truth map: vertex A.vts[k] of A to
vertex B.vts[k] of B (rows that repeat a vertex of A keep the last one; vertices of A outside
the .vts rows keep our image, and are not scored). Then prints, each error scored by
`shapecorr eval` (mean direct x100, fast-marching geodesics on B over sqrt(area of B)):
- the error of our map and of the ground-truth map (its floor: repeated rows);
- ZoomOut in the adjoint-free form `phi_a C` against `phi_b`, `C = phi_a^T M_a phi_b[T]`
  (cotangent Laplacian, lumped mass, shapes scaled to unit area, scipy eigsh): one step at
  k = 100 and k = 200 from each map, and 12 steps at k = 100 (where the iteration goes on its
  own);
- the WKS residual of each map: the mass-weighted mean over the distinct .vts vertices of A of
  `|WKS_A(v) - WKS_B(T v)|_1`, 32 log-spaced energies over 100 eigenpairs, each energy
  normalised to unit L2 norm (M-weighted);
- the mean geodesic distortion `|d_A(s_i, s_j) - d_B(T s_i, T s_j)|` at 64 farthest points of
  A among the .vts vertices (potpourri3d's heat method, units of sqrt(area));
- with --smooth: the map smoothed 5 times (B's coordinates pulled back to A, smoothed by
  `(M + t L)^-1 M` with t = 1e-4, then the nearest vertex of B in space), and 12 ZoomOut steps
  at k = 100 whose embedding also holds those smoothed coordinates (weight 300), from each map.
None of these measures uses the truth; they show whether an intrinsic criterion prefers the
true map to ours (see "What is left" in the README). Needs numpy, scipy and potpourri3d (the
peers' venv of bench/setup-peers.sh).
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", default=os.path.join(common.ROOT, "..", "shared", "data", "TOSCA_Isometric_5k"))
    ap.add_argument("--python", default=None)
    ap.add_argument("--smooth", action="store_true")
    ap.add_argument("names", nargs="+")
    args = ap.parse_args()
    if len(args.names) % 2:
        sys.exit("give pairs of mesh names: A B [A B ...]")
    py = common.peers_python(args.python)
    np = common.numpy_or_reexec(py, __file__)
    import scipy.sparse as sp
    import scipy.sparse.linalg as sla
    from scipy.spatial import cKDTree
    import potpourri3d as pp3d

    d = os.path.join(args.dataset, "vtx_5k")
    if not os.path.isdir(d):
        sys.exit(f"{d}: dataset absent (expected meshes in DATASET/vtx_5k, ground truth in corres/)")
    exe = common.build()

    def read_off(path):
        try:
            return common.read_off_arrays(np, path)
        except ValueError as e:
            sys.exit(f"{path}: {e}")

    def laplacian(v, f):
        """Cotangent stiffness L (positive semi-definite) and lumped masses (one third of the
        incident triangles' areas)."""
        n = len(v)
        rows, cols, vals = [], [], []
        for k in range(3):
            i, j, o = f[:, k], f[:, (k + 1) % 3], f[:, (k + 2) % 3]
            e1, e2 = v[i] - v[o], v[j] - v[o]
            cot = (e1 * e2).sum(1) / np.linalg.norm(np.cross(e1, e2), axis=1)
            rows += [i, j]
            cols += [j, i]
            vals += [0.5 * cot, 0.5 * cot]
        w = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))
        lap = (sp.diags(np.asarray(w.sum(1)).ravel()) - w).tocsc()
        fa = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
        mass = np.zeros(n)
        for k in range(3):
            np.add.at(mass, f[:, k], fa / 3)
        return lap, mass

    def spectrum(lap, mass, k):
        m = mass / mass.sum()
        w, p = sla.eigsh(lap, k, sp.diags(m), sigma=-1e-6)
        return w, p, m

    def wks(w, p, energies, sigma):
        lw = np.log(np.maximum(w[1:], 1e-12))
        c = np.exp(-(energies[None, :] - lw[:, None]) ** 2 / (2 * sigma * sigma))
        c /= c.sum(0)
        return (p[:, 1:] ** 2) @ c

    for a, b in zip(args.names[::2], args.names[1::2]):
        ma_path, mb_path = os.path.join(d, a + ".off"), os.path.join(d, b + ".off")
        va_path, vb_path = os.path.join(d, "corres", a + ".vts"), os.path.join(d, "corres", b + ".vts")
        for path in (ma_path, mb_path, va_path, vb_path):
            if not os.path.isfile(path):
                sys.exit(f"{path}: absent")
        work = tempfile.mkdtemp(prefix="intrinsic_limits_")
        subprocess.run([exe, "match", ma_path, mb_path, "--out", os.path.join(work, "m"), "--quiet"], check=True)
        ours = np.loadtxt(os.path.join(work, "m", "map.txt"), dtype=int)

        def err(images):
            path = os.path.join(work, "eval_map.txt")
            np.savetxt(path, images, fmt="%d")
            r = subprocess.run([exe, "eval", "--map", path, "--target", mb_path, "--source-vts", va_path, "--target-vts", vb_path], capture_output=True, text=True, check=True)
            return 100 * json.loads(r.stdout)["direct"]["mean"]

        va, fa = read_off(ma_path)
        vb, fb = read_off(mb_path)
        av = np.loadtxt(va_path, dtype=int) - 1
        bv = np.loadtxt(vb_path, dtype=int) - 1
        truth = ours.copy()
        truth[av] = bv
        print(f"{a} -> {b}: ours {err(ours):.2f}, ground-truth map {err(truth):.2f} ({len(av)} rows, {len(set(av))} distinct vertices of A)")

        la, mass_a = laplacian(va, fa)
        lb, mass_b = laplacian(vb, fb)
        wa, pa, ma = spectrum(la, mass_a, 200)
        wb, pb, mb = spectrum(lb, mass_b, 200)

        def zoomout_step(images, k):
            c = pa[:, :k].T @ (ma[:, None] * pb[images, :k])
            return cKDTree(pb[:, :k]).query(pa[:, :k] @ c)[1]

        for name, m in (("ground truth", truth), ("ours", ours)):
            one = {k: err(zoomout_step(m, k)) for k in (100, 200)}
            t = m
            for _ in range(12):
                t = zoomout_step(t, 100)
            print(f"  ZoomOut from {name}: one step k=100 {one[100]:.2f}, k=200 {one[200]:.2f}; 12 steps at k=100 {err(t):.2f}")

        lw = np.log(wa[1:100])
        energies = np.linspace(lw.min() + 0.02 * (lw.max() - lw.min()), lw.max() * 0.98, 32)
        sigma = 7 * (energies[1] - energies[0])
        fa_w = wks(wa[:100], pa[:, :100], energies, sigma)
        fb_w = wks(wb[:100], pb[:, :100], energies, sigma)
        fa_w /= np.sqrt((ma[:, None] * fa_w ** 2).sum(0))
        fb_w /= np.sqrt((mb[:, None] * fb_w ** 2).sum(0))
        sel = np.unique(av)
        res = {name: np.average(np.abs(fa_w[sel] - fb_w[m[sel]]).sum(1), weights=ma[sel]) for name, m in (("truth", truth), ("ours", ours))}
        print(f"  WKS residual: ground truth {res['truth']:.4f}, ours {res['ours']:.4f}")

        sa = pp3d.MeshHeatMethodDistanceSolver(va, fa, t_coef=0.5)
        sb = pp3d.MeshHeatMethodDistanceSolver(vb, fb, t_coef=0.5)
        ra, rb = np.sqrt(mass_a.sum()), np.sqrt(mass_b.sum())
        samples = [int(av[0])]
        dmin = sa.compute_distance(samples[0])
        for _ in range(63):
            s = int(av[np.argmax(dmin[av])])
            samples.append(s)
            dmin = np.minimum(dmin, sa.compute_distance(s))
        da = np.array([sa.compute_distance(s)[samples] for s in samples]) / ra
        dis = {}
        for name, m in (("truth", truth), ("ours", ours)):
            db = np.array([sb.compute_distance(int(m[s]))[m[samples]] for s in samples]) / rb
            dis[name] = np.abs(da - db).mean()
        print(f"  geodesic distortion at 64 points: ground truth {dis['truth']:.4f}, ours {dis['ours']:.4f}")

        if args.smooth:
            xb = vb / rb
            tree = cKDTree(xb)
            m_a = sp.diags(mass_a / mass_a.sum())
            solve = sla.factorized((m_a + 1e-4 * la).tocsc())
            t = ours
            for _ in range(5):
                y = xb[t]
                ys = np.column_stack([solve(m_a @ y[:, c]) for c in range(3)])
                t = tree.query(ys)[1]
            print(f"  smoothed 5 times (t = 1e-4): {err(t):.2f}")
            # ZoomOut at k = 100 with the smoothed coordinates in its embedding (weight 300
            # against eigenfunctions of unit mean square), 12 steps from each map.
            emb_b = cKDTree(np.hstack([pb[:, :100], 300 * xb]))
            for name, m in (("ground truth", truth), ("ours", ours)):
                t = m
                for _ in range(12):
                    c = pa[:, :100].T @ (ma[:, None] * pb[t, :100])
                    y = xb[t]
                    ys = np.column_stack([solve(m_a @ y[:, c2]) for c2 in range(3)])
                    t = emb_b.query(np.hstack([pa[:, :100] @ c, 300 * ys]))[1]
                print(f"  ZoomOut with smoothed coordinates, 12 steps from {name}: {err(t):.2f}")


if __name__ == "__main__":
    main()
