"""Set-up shared by the benchmark scripts: the peers' interpreter, numpy, the release build."""
import glob
import itertools
import json
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def peers_python(given):
    """The peers' venv interpreter (created by bench/setup-peers.sh unless given)."""
    if given:
        return given
    venv = subprocess.run(["bash", os.path.join(ROOT, "bench", "setup-peers.sh")],
                          check=True, capture_output=True, text=True).stdout.strip()
    return os.path.join(venv, "bin", "python")


def numpy_or_reexec(py, script):
    """numpy, re-running `script` with the peers' interpreter when this one lacks it."""
    try:
        import numpy
        return numpy
    except ImportError:
        os.execv(py, [py, os.path.abspath(script), "--python", py] + sys.argv[1:])


def read_off_arrays(np, path):
    """Vertices (`V x 3` floats) and triangles (`F x 3`, 0-based) of the OFF file `path`, as numpy
    arrays (`np` is the numpy module); ValueError (or OSError) when the file is not a readable
    triangle OFF whose faces index its vertices."""
    t = open(path).read().split()
    if not t or t[0] != "OFF":
        raise ValueError("not an OFF file")
    nv, nf = int(t[1]), int(t[2])
    v = np.array(t[4:4 + 3 * nv], float).reshape(nv, 3)
    f = np.array(t[4 + 3 * nv:4 + 3 * nv + 4 * nf], int).reshape(nf, 4)[:, 1:]
    if f.size and (f.min() < 0 or f.max() >= nv):
        raise ValueError(f"a face index outside 0..{nv - 1}")
    return v, f


def read_off(path):
    """Vertices (a list of `(x, y, z)` tuples) and triangles (a list of 0-based `(i, j, k)`
    tuples) of the triangle OFF file `path`, in plain Python; exits with a message naming the file
    when it cannot be read, is not an OFF file, holds fewer vertices or faces than it announces,
    or has a face index outside its vertices."""
    try:
        t = open(path).read().split()
        if not t or t[0] != "OFF":
            raise ValueError("not an OFF file")
        nv, nf = int(t[1]), int(t[2])
        xs = [float(x) for x in t[4:4 + 3 * nv]]
        if len(xs) != 3 * nv:
            raise ValueError(f"{nv} vertices announced, {len(xs) // 3} given")
        v = [tuple(xs[3 * i:3 * i + 3]) for i in range(nv)]
        o = 4 + 3 * nv
        f = [tuple(int(x) for x in t[o + 4 * i + 1:o + 4 * i + 4]) for i in range(nf)]
        if any(len(q) != 3 for q in f):
            raise ValueError(f"{nf} faces announced, fewer given")
        if any(not 0 <= x < nv for q in f for x in q):
            raise ValueError(f"a face index outside 0..{nv - 1}")
        return v, f
    except (OSError, ValueError, IndexError) as e:
        sys.exit(f"{path}: {e}")


def build():
    """Builds the release binary and returns its path; with SHAPECORR_EXE set, that binary
    instead (e.g. a copy, so that rebuilding during a long benchmark does not change it)."""
    exe = os.environ.get("SHAPECORR_EXE")
    if exe:
        if not os.path.isfile(exe):
            sys.exit(f"SHAPECORR_EXE={exe}: no such file")
        return exe
    subprocess.run(["cargo", "build", "--release", "-q"], cwd=ROOT, check=True)
    return os.path.join(ROOT, "target", "release", "shapecorr")


def dataset_roots(data, which):
    """`(name, folder)` of the datasets `which` (tosca, faust or both) under `data`."""
    sets = []
    if which in ("tosca", "both"):
        sets.append(("TOSCA_r", os.path.join(data, "TOSCA_Isometric_5k")))
    if which in ("faust", "both"):
        sets.append(("FAUST_r", os.path.join(data, "FAUST_5k")))
    return sets


def pairs_of(root):
    """The meshes' folder of a dataset and its pairs as `shapecorr bench` picks them: those of
    test_pairs.txt when every shape is present, else every pair of the shapes present."""
    vdir = os.path.join(root, "vtx_5k") if os.path.isdir(os.path.join(root, "vtx_5k")) else root
    names = sorted(f[:-4] for f in os.listdir(vdir) if f.endswith(".off"))
    tp = os.path.join(root, "test_pairs.txt")
    if os.path.isfile(tp):
        ps = [l.split() for l in open(tp) if l.strip()]
        if all(a in names and b in names for a, b in ps):
            return vdir, ps
    return vdir, [list(p) for p in itertools.combinations(names, 2)]


def spread(pairs, limit):
    """`limit` of `pairs` evenly spread over the list (as `shapecorr bench --limit`); all of
    them when `limit` is 0 or not below their count."""
    if limit and len(pairs) > limit:
        stride = len(pairs) / limit
        return [pairs[int(i * stride)] for i in range(limit)]
    return pairs


def bench_pairs(run):
    """The per-pair records of a `shapecorr bench` output folder (RUN/pairs/*.json, in name
    order). Exits with a message naming the folder when it has none, or the file that cannot be
    read as JSON."""
    paths = sorted(glob.glob(os.path.join(run, "pairs", "*.json")))
    if not paths:
        raise SystemExit(f"{run}: no per-pair JSON in {run}/pairs (a `shapecorr bench` output directory?)")
    out = []
    for p in paths:
        try:
            with open(p) as f:
                out.append(json.load(f))
        except (OSError, ValueError) as e:
            raise SystemExit(f"{p}: cannot read it as JSON ({e})")
    return out
