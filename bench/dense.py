#!/usr/bin/env python3
"""Dense-map benchmark: shapecorr's whole pipeline (`shapecorr bench`) against pyFM's quickstart
pipeline (bench/peer_fmap.py) on the same pairs, both scored by `shapecorr eval` (fast-marching
geodesics on the target over sqrt(area), direct, no symmetric credit).

Usage: bench/dense.py [--data DIR] [--python VENV_PYTHON] [--dataset tosca|faust|both]
                      [--limit N] [--no-peer] [--out DIR] [-- extra shapecorr bench arguments]

Prints a markdown table per class (mean error x100 of each pipeline, pairs above 5, seconds per
pair end to end: shapecorr's matching plus both shapes' operator and eigenpairs, pyFM's whole
script after imports) and writes OUT/dense-<dataset>.json.
"""
import argparse
import json
import os
import subprocess
import sys
import time

from common import ROOT, build, peers_python


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=os.path.join(ROOT, "..", "shared", "data"))
    ap.add_argument("--python", default=None)
    ap.add_argument("--dataset", default="both")
    ap.add_argument("--limit", type=int, default=0)
    ap.add_argument("--no-peer", action="store_true")
    ap.add_argument("--out", default=os.path.join(ROOT, "target", "bench-dense"))
    ap.add_argument("extra", nargs="*")
    a = ap.parse_args()
    exe = build()
    py = None if a.no_peer else peers_python(a.python)
    sets = []
    if a.dataset in ("tosca", "both"):
        sets.append(("TOSCA_r", os.path.join(a.data, "TOSCA_Isometric_5k")))
    if a.dataset in ("faust", "both"):
        sets.append(("FAUST_r", os.path.join(a.data, "FAUST_5k")))
    os.makedirs(a.out, exist_ok=True)
    for name, root in sets:
        if not os.path.isdir(root):
            sys.exit(f"data absent: {root}")
        out = os.path.join(a.out, name)
        cmd = [exe, "bench", "--dataset", root, "--out", out, "--force", "--quiet"]
        if a.limit:
            cmd += ["--limit", str(a.limit)]
        t = time.perf_counter()
        subprocess.run(cmd + a.extra, check=True)
        ours_wall = time.perf_counter() - t
        summary = json.load(open(os.path.join(out, "summary.json")))
        pairs = sorted(os.listdir(os.path.join(out, "pairs")))
        vdir = os.path.join(root, "vtx_5k") if os.path.isdir(os.path.join(root, "vtx_5k")) else root
        cdir = os.path.join(vdir, "corres")
        rows = []
        for f in pairs:
            j = json.load(open(os.path.join(out, "pairs", f)))
            x, y = j["a"], j["b"]
            ours = (j["dense"] or j["sparse"])["direct"]["mean"]
            row = {"a": x, "b": y, "ours": ours, "ours_seconds": j["end_to_end_seconds"]}
            if py:
                mp = os.path.join(out, f"pyfm-{x}-{y}.txt")
                r = subprocess.run([py, os.path.join(ROOT, "bench", "peer_fmap.py"), os.path.join(vdir, f"{x}.off"),
                                    os.path.join(vdir, f"{y}.off"), mp], check=True, capture_output=True, text=True)
                row["pyfm_seconds"] = json.loads(r.stdout.strip().splitlines()[-1])["seconds"]
                ev = json.loads(subprocess.run([exe, "eval", "--map", mp, "--target", os.path.join(vdir, f"{y}.off"),
                                                "--source-vts", os.path.join(cdir, f"{x}.vts"), "--target-vts",
                                                os.path.join(cdir, f"{y}.vts")], check=True, capture_output=True,
                                               text=True).stdout)
                row["pyfm"] = ev["direct"]["mean"]
            rows.append(row)
            print(f"{x} -> {y}: shapecorr {100 * ours:.2f}" + (f", pyFM {100 * row['pyfm']:.2f}" if py else ""), file=sys.stderr)
        json.dump({"rows": rows, "shapecorr_summary": summary, "shapecorr_wall_seconds": ours_wall},
                  open(os.path.join(a.out, f"dense-{name}.json"), "w"), indent=1)
        classes = {}
        for r in rows:
            c = "faust" if r["a"].startswith("tr_reg") else r["a"].rstrip("0123456789")
            classes.setdefault(c, []).append(r)
        classes["all"] = rows
        print(f"\n{name}: {len(rows)} pairs, direct mean error x100 (no symmetric credit)\n")
        print("| class | pairs | shapecorr | pyFM | shapecorr pairs > 5 | pyFM pairs > 5 | shapecorr s/pair | pyFM s/pair |")
        print("|---|---|---|---|---|---|---|---|")
        for c, rs in classes.items():
            n = len(rs)
            m = lambda k: sum(r[k] for r in rs) / n
            bad = lambda k: sum(1 for r in rs if r[k] > 0.05)
            if py:
                print(f"| {c} | {n} | {100 * m('ours'):.2f} | {100 * m('pyfm'):.2f} | {bad('ours')} | {bad('pyfm')} | {m('ours_seconds'):.2f} | {m('pyfm_seconds'):.2f} |")
            else:
                print(f"| {c} | {n} | {100 * m('ours'):.2f} | - | {bad('ours')} | - | {m('ours_seconds'):.2f} | - |")


if __name__ == "__main__":
    main()
