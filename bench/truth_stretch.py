#!/usr/bin/env python3
"""Where the ground truth itself is not an isometry, and how much of a map's error lies there.

Usage:
    bench/truth_stretch.py --maps RUN/maps [--dataset ../shared/data/TOSCA_Isometric_5k]
                           [--python PY] [--rings 6] [--min-span 0.04] [--high 0.2] [--low 0.1]
                           [--colors A-B --colors-out DIR] [--json OUT]

RUN is the output of `shapecorr bench --save-maps --out RUN` on the same dataset: RUN/maps/A-B.txt
holds line i: the 0-based vertex of B matched to vertex i of A (A to B). The pairs are those
`shapecorr bench` takes on DATASET (bench/common.py `pairs_of`); pairs without a saved map are
skipped and counted.

For each pair A -> B:
- the truth's vertex map: vertex A.vts[k] of A to vertex B.vts[k] of B (the first row of each
  vertex of A; 0-based after reading the 1-based .vts);
- the truth's stretch at each vertex v of A that the truth lists: the median, over the vertices u
  within `--rings` edges of v on A that the truth lists and lie farther than `--min-span` (units
  of sqrt(area of B)) from v in space, of |log(|x_B(T u) - x_B(T v)| / |x_A(u) - x_A(v)|)|, with
  A scaled to B's area. 0 for an isometry that is also rigid at that scale; a part of the body
  stretched by 30% between the poses scores about 0.26. (The truth's rounding to vertices adds
  to it; `--min-span` keeps the pairs of vertices nearer than about two edges out.)
- the map's error at each ground-truth row k: the straight-line distance on B between
  map(A.vts[k]) and B.vts[k], over sqrt(area of B), x100 (a proxy for `shapecorr eval`'s
  fast-marching geodesic error: on the pairs below 5, a median 0.88 of it on TOSCA_r and 0.96
  on FAUST_r).

Prints per class (the name without its digits), over its pairs whose error is below 5 (a wrong
start is another matter; the error is that of RUN/pairs/A-B.json, `shapecorr bench`'s geodesic
one, when that file is there, else this straight-line one): the median stretch, the mean error,
the mean error on the rows whose vertex of A has stretch above `--high` and below `--low`, and
the shares of rows above `--high` and below `--low`, and the correlation over those pairs
between a pair's median stretch and its mean error; then that correlation over all classes. With `--colors A-B --colors-out DIR`:
DIR/A-B.error.txt and DIR/A-B.stretch.txt, one "r g b" line per vertex of A (blue 0 to red:
error 6, stretch 0.3), for
`shapecorr render DATASET/vtx_5k/A.off --colors FILE --out IMG.png`. Needs numpy and scipy (the
peers' venv of bench/setup-peers.sh).
"""
import argparse
import json
import os
import re
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", default=os.path.join(common.ROOT, "..", "shared", "data", "TOSCA_Isometric_5k"))
    ap.add_argument("--maps", required=True)
    ap.add_argument("--python", default=None)
    ap.add_argument("--rings", type=int, default=6)
    ap.add_argument("--min-span", type=float, default=0.04)
    ap.add_argument("--high", type=float, default=0.2)
    ap.add_argument("--low", type=float, default=0.1)
    ap.add_argument("--colors", default=None)
    ap.add_argument("--colors-out", default=None)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    if args.rings < 1:
        sys.exit("--rings must be at least 1")
    if bool(args.colors) != bool(args.colors_out):
        sys.exit("--colors and --colors-out go together")
    if not os.path.isdir(args.dataset):
        sys.exit(f"{args.dataset}: dataset absent (expected meshes in DATASET/vtx_5k, ground truth in corres/)")
    if not os.path.isdir(args.maps):
        sys.exit(f"{args.maps}: no such folder (give RUN/maps of `shapecorr bench --save-maps --out RUN`)")
    py = common.peers_python(args.python)
    np = common.numpy_or_reexec(py, __file__)
    import scipy.sparse as sp

    vdir, pairs = common.pairs_of(args.dataset)
    if not pairs:
        sys.exit(f"{args.dataset}: no meshes (expected DATASET/vtx_5k/*.off)")
    if args.colors and args.colors not in {f"{a}-{b}" for a, b in pairs}:
        sys.exit(f"--colors {args.colors}: not a pair of {args.dataset} (names as A-B, e.g. {pairs[0][0]}-{pairs[0][1]})")
    cdir = os.path.join(vdir, "corres")

    def loaded(path, what, read):
        """`read(path)`, or a clear exit naming the file when it is missing or malformed."""
        try:
            return read(path)
        except (OSError, ValueError, IndexError) as e:
            sys.exit(f"{path}: cannot read {what} ({e})")

    def read_off(path):
        return loaded(path, "the mesh", lambda p: common.read_off_arrays(np, p))

    def area(v, f):
        return 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1).sum()

    def read_vts(name, n):
        t = loaded(os.path.join(cdir, name + ".vts"), "the ground truth", lambda p: np.loadtxt(p, int).ravel() - 1)
        if t.size == 0:
            sys.exit(f"{name}.vts: no rows")
        if t.min() < 0 or t.max() >= n:
            sys.exit(f"{name}.vts: index out of range (1..{n})")
        return t

    balls = {}

    def ball(name, f, n):
        """Vertices within `rings` edges of each vertex (CSR rows)."""
        if name not in balls:
            e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
            a1 = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
            a1 = ((a1 + a1.T) > 0).astype(float) + sp.eye(n)
            r = a1
            for _ in range(args.rings - 1):
                r = ((r @ a1) > 0).astype(float)
            balls[name] = r.tocsr()
        return balls[name]

    def colors(x, top):
        t = np.clip(x / top, 0, 1)
        return np.stack([255 * t, 255 * (1 - np.abs(2 * t - 1)), 255 * (1 - t)], 1).astype(int)

    def bench_error(a, b):
        """The pair's direct error x100 in RUN/pairs/A-B.json (`shapecorr bench`'s geodesic one),
        when that file is there."""
        f = os.path.join(args.maps, "..", "pairs", f"{a}-{b}.json")
        try:
            return 100 * json.load(open(f))["dense"]["direct"]["mean"]
        except (OSError, KeyError, TypeError, ValueError):
            return None

    def below5(r):
        return (r["bench_error"] if r["bench_error"] is not None else r["error"]) < 5

    rows, skipped = [], 0
    for a, b in pairs:
        mp = os.path.join(args.maps, f"{a}-{b}.txt")
        if not os.path.isfile(mp):
            skipped += 1
            continue
        va, fa = read_off(os.path.join(vdir, a + ".off"))
        vb, fb = read_off(os.path.join(vdir, b + ".off"))
        ta, tb = read_vts(a, len(va)), read_vts(b, len(vb))
        if len(ta) != len(tb):
            sys.exit(f"{a}.vts and {b}.vts: {len(ta)} and {len(tb)} rows")
        m = loaded(mp, "the map", lambda p: np.loadtxt(p, int).ravel())
        if len(m) != len(va) or m.min() < 0 or m.max() >= len(vb):
            sys.exit(f"{mp}: expected {len(va)} lines of vertices of {b} (0..{len(vb) - 1})")
        s = np.sqrt(area(vb, fb))
        va = va * (s / np.sqrt(area(va, fa)))
        img = -np.ones(len(va), int)
        img[ta[::-1]] = tb[::-1]
        r = ball(a, fa, len(va))
        stretch = np.full(len(va), np.nan)
        for v in np.flatnonzero(img >= 0):
            u = r.indices[r.indptr[v]:r.indptr[v + 1]]
            u = u[img[u] >= 0]
            da = np.linalg.norm(va[u] - va[v], axis=1)
            db = np.linalg.norm(vb[img[u]] - vb[img[v]], axis=1)
            ok = (da > args.min_span * s) & (db > 0)
            if ok.sum() >= 5:
                stretch[v] = np.median(np.abs(np.log(db[ok] / da[ok])))
        err = np.linalg.norm(vb[m[ta]] - vb[tb], axis=1) / s * 100
        sr = stretch[ta]
        known = ~np.isnan(sr)
        hi, lo = known & (sr > args.high), known & (sr < args.low)
        row = {
            "pair": f"{a}-{b}",
            "class": re.sub(r"\d+", "", a),
            "stretch_median": float(np.nanmedian(stretch)),
            "error": float(err.mean()),
            "error_high": float(err[hi].mean()) if hi.any() else None,
            "error_low": float(err[lo].mean()) if lo.any() else None,
            "share_high": float(hi.mean()),
            "share_low": float(lo.mean()),
            "bench_error": bench_error(a, b),
        }
        rows.append(row)
        if args.colors == row["pair"]:
            os.makedirs(args.colors_out, exist_ok=True)
            ev, cnt = np.zeros(len(va)), np.zeros(len(va))
            np.add.at(ev, ta, err)
            np.add.at(cnt, ta, 1)
            np.savetxt(os.path.join(args.colors_out, row["pair"] + ".error.txt"), colors(np.where(cnt > 0, ev / np.maximum(cnt, 1), 0), 6.0), fmt="%d")
            np.savetxt(os.path.join(args.colors_out, row["pair"] + ".stretch.txt"), colors(np.nan_to_num(stretch), 0.3), fmt="%d")
        print(f"{row['pair']}: stretch {row['stretch_median']:.3f}, error {row['error']:.2f}", file=sys.stderr, flush=True)
    if not rows:
        sys.exit(f"no saved map of any pair of {args.dataset} in {args.maps}")
    if args.colors and all(r["pair"] != args.colors for r in rows):
        sys.exit(f"--colors {args.colors}: no saved map of that pair in {args.maps}")

    def mean(xs):
        xs = [x for x in xs if x is not None]
        return sum(xs) / len(xs) if xs else float("nan")

    def corr_of(g):
        """Correlation over the pairs `g` (at least 5) between a pair's median stretch and its error."""
        if len(g) < 5:
            return float("nan")
        x, y = np.array([r["stretch_median"] for r in g]), np.array([r["error"] for r in g])
        return float(np.corrcoef(x, y)[0, 1])

    def fmt(x):
        return f"{x:.3f}" if x == x else ""

    print(f"{len(rows)} pairs ({skipped} without a saved map); errors x100, straight line on B over sqrt(area of B)")
    print(f"| class | pairs (below 5) | median stretch | error | error where stretch > {args.high} | error where stretch < {args.low} | rows with stretch > {args.high} | rows with stretch < {args.low} | correlation |")
    print("|---|---|---|---|---|---|---|---|---|")
    classes = sorted({r["class"] for r in rows})
    for c in classes + ["all"]:
        g = [r for r in rows if c in ("all", r["class"])]
        ok = [r for r in g if below5(r)]
        if not ok:
            print(f"| {c} | {len(g)} (0) | | | | | | | |")
            continue
        print(f"| {c} | {len(g)} ({len(ok)}) | {np.median([r['stretch_median'] for r in ok]):.3f} | {mean([r['error'] for r in ok]):.2f} | "
              f"{mean([r['error_high'] for r in ok]):.2f} | {mean([r['error_low'] for r in ok]):.2f} | {mean([r['share_high'] for r in ok]):.3f} | {mean([r['share_low'] for r in ok]):.3f} | {fmt(corr_of(ok))} |")
    ok = [r for r in rows if below5(r)]
    corr = corr_of(ok)
    print(f"correlation over the {len(ok)} pairs with error below 5, pair median stretch against pair error: {corr:.3f}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"pairs": rows, "correlation": corr, "skipped": skipped, "options": vars(args)}, fh, indent=1)


if __name__ == "__main__":
    main()
