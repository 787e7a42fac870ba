#!/usr/bin/env python3
"""Markdown table from a `shapecorr bench` output folder and, optionally, bench/peer_dense.py's
pyFM results on some of the same pairs.

Usage: bench/dense_table.py BENCH_OUT [PYFM_JSON] [--label NAME]
"""
import json
import os
import sys


def main():
    out = sys.argv[1]
    peer = sys.argv[2] if len(sys.argv) > 2 and not sys.argv[2].startswith("--") else None
    rows = {}
    for f in sorted(os.listdir(os.path.join(out, "pairs"))):
        j = json.load(open(os.path.join(out, "pairs", f)))
        d = j["dense"] or j["sparse"]
        rows[(j["a"], j["b"])] = {"err": 100 * d["direct"]["mean"], "sym": 100 * d["symmetric"]["mean"] if d["symmetric"] else float("nan"),
                                  "secs": j["end_to_end_seconds"], "match_secs": j["seconds"]}
    py = {}
    if peer:
        for r in json.load(open(peer)):
            py[(r["a"], r["b"])] = r
    cls = lambda a: "faust" if a.startswith("tr_reg") else a.rstrip("0123456789")
    groups = {}
    for k, v in rows.items():
        groups.setdefault(cls(k[0]), []).append((k, v))
    groups["all"] = list(rows.items())
    print("| class | pairs | shapecorr mean x100 | sym | pairs > 5 | worst | s/pair (end to end) | pyFM pairs | shapecorr on them | pyFM on them | pyFM pairs > 5 | pyFM s/pair |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for c, items in groups.items():
        n = len(items)
        m = sum(v["err"] for _, v in items) / n
        s = sum(v["sym"] for _, v in items) / n
        bad = sum(1 for _, v in items if v["err"] > 5)
        worst = max(v["err"] for _, v in items)
        t = sum(v["secs"] for _, v in items) / n
        both = [(v, py[k]) for k, v in items if k in py]
        if both:
            nb = len(both)
            ours_b = sum(v["err"] for v, _ in both) / nb
            py_b = sum(100 * p["error"] for _, p in both) / nb
            py_bad = sum(1 for _, p in both if p["error"] > 0.05)
            py_t = sum(p["seconds"] for _, p in both) / nb
            extra = f"{nb} | {ours_b:.2f} | {py_b:.2f} | {py_bad} | {py_t:.2f}"
        else:
            extra = "0 | - | - | - | -"
        print(f"| {c} | {n} | {m:.2f} | {s:.2f} | {bad} | {worst:.2f} | {t:.2f} | {extra} |")


if __name__ == "__main__":
    main()
