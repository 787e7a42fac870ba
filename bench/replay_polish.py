#!/usr/bin/env python3
"""Replays a stricter guard of the transport polish (README, "Dense map", step 8) on `shapecorr
bench` runs.

Each pair's JSON (OUT/pairs/A-B.json) holds the error of the kept map before the polish
(`finals[].direct_mean` of the kept final) and after it (`dense`, when the polish was
accepted), with both maps' seams (`polish.seam_before`, `polish.seam_after`). A guard that
rejects the polished map when `seam_after > R * seam_before + C` only chooses between those two
maps, so its mean error is exact. Prints, for each run, the means with and without the polish,
the pairs whose seam grew most, then the mean error, rejections and pairs above 5 (x100) for a
grid of R and C.

Usage: bench/replay_polish.py RUN [RUN ...]  (runs of this round's binary or later: older ones
lack the seams or the pre-polish errors of single-map pairs, and are refused).
"""
import glob
import json
import statistics as st
import sys


def load(run):
    pairs = [json.load(open(f)) for f in sorted(glob.glob(run + "/pairs/*.json"))]
    if not pairs:
        raise SystemExit(f"{run}: no pairs/*.json (not a `shapecorr bench` output)")
    rows = []
    for p in pairs:
        name = p["a"] + "-" + p["b"]
        pol, kept = p.get("polish"), [f for f in p.get("finals") or [] if f.get("kept")]
        if pol is None or "seam_after" not in pol or not kept or "direct_mean" not in kept[0]:
            raise SystemExit(f"{run}: {name} lacks the polish seams or the pre-polish error (a run before this round?)")
        rows.append((name, pol, 100 * kept[0]["direct_mean"], 100 * p["dense"]["direct"]["mean"]))
    return rows


def main():
    runs = sys.argv[1:]
    if not runs:
        raise SystemExit(__doc__)
    data = [load(r) for r in runs]
    for run, rows in zip(runs, data):
        acc = [r for r in rows if r[1]["accepted"]]
        print(f"{run}: {len(rows)} pairs, polish accepted on {len(acc)}; mean x100 {st.mean(r[3] for r in rows):.3f} (without the polish {st.mean(r[2] for r in rows):.3f})")
        growth = sorted((r[1]["seam_after"] - r[1]["seam_before"], r[3] - r[2], r[0]) for r in acc)
        print("  largest seam growth (growth, error change, pair):", [(round(g, 2), round(e, 2), n) for g, e, n in growth[-6:]])
    for ratio in (1.0, 1.1, 1.25, 1.5, 2.0):
        for add in (0.0, 0.1, 0.25, 0.5):
            cells = []
            for rows in data:
                errors, rejected = [], 0
                for _, pol, pre, post in rows:
                    if pol["accepted"] and pol["seam_after"] > ratio * pol["seam_before"] + add:
                        errors.append(pre)
                        rejected += 1
                    else:
                        errors.append(post)
                cells.append(f"{st.mean(errors):.3f} (rejected {rejected}, above 5: {sum(e > 5 for e in errors)})")
            print(f"R {ratio} C {add}: " + " | ".join(cells))


if __name__ == "__main__":
    main()
