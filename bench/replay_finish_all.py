#!/usr/bin/env python3
"""Replays the trigger of the last resort for torn maps ("Dense map", step 7 of the README:
`--finish-all-seam`, `--finish-all-orientation`, `--finish-all-starts`, `--finish-all-slack`)
offline, from a default run and a run that finished every screened start.

Usage:
    shapecorr bench --spectra-per-pair --out BASE                     (the default pipeline)
    shapecorr bench --spectra-per-pair --final-candidates 8 --out ALL (every distinct start)
    bench/replay_finish_all.py --base BASE --all ALL [--seam 0.5,0.4,0.3,0.25,0.2,0.15,0.1]
        [--orientation 0.92] [--starts 2] [--slack 1.05]

For each pair, BASE's kept final map (`finals[]` with `kept` in BASE/pairs/A-B.json) is the map
the rule looks at. When its seam is above the threshold and its orientation agreement below
`--orientation`, the starts that BASE did not finish are taken from ALL's finals, at most
`--starts` of them (0: all) by their screened score (distortion over orientation agreement to
the fourth power); of those that score below `--slack` times the kept map's score, the one with
the shortest seam replaces it. That is the rule with `--no-finish-all-earlier` (the default
before the third sitting of 2026-12-25); the default now also lets the kept map and the maps
finished before compete, which this script does not replay.

The error of a pair is its kept final's `direct_mean`, before the polish, the reverse check
and the snap (x100). The replay is approximate: it does not know which starts the pipeline
skips as near-duplicates of finished ones, nor what the reverse check would do with another
map. So a threshold it suggests must be checked with real runs (the README's runs `fa25`, then
`fa1`). Prints, per threshold, the mean, the pairs above 5, the pairs where the rule runs, the
maps it finishes and the pairs whose map it changes by more than 0.5.
"""
import argparse
import statistics

from common import bench_pairs


def load(run):
    """RUN's per-pair records by pair name (A-B)."""
    return {f"{d['a']}-{d['b']}": d for d in bench_pairs(run)}


def screened_score(pair, start):
    s = pair["screening"][start]
    return s["distortion"] / max(s["orientation_agreement"], 1e-3) ** 4


def kept_final(name, pair, run):
    kept = [f for f in pair.get("finals") or [] if f.get("kept")]
    if not kept:
        raise SystemExit(f"{run}/pairs/{name}.json: no kept final map (a run of the whole pipeline?)")
    if "direct_mean" not in kept[0]:
        raise SystemExit(f"{run}/pairs/{name}.json: finals without ground-truth errors")
    return kept[0]


def replay(base, every, seam, orientation, starts, slack):
    """(errors x100 by pair, changed [(pair, before, after)], pairs where the rule runs, maps it finishes)."""
    errors, changed, runs, finished = {}, [], 0, 0
    for name in sorted(base):
        b, a = base[name], every[name]
        kept = kept_final(name, b, "BASE")
        out = kept
        if kept["seam"] > seam and kept["orientation_agreement"] < orientation:
            taken = {f["start"] for f in b["finals"]}
            more = sorted((f for f in a["finals"] if f["start"] not in taken), key=lambda f: screened_score(a, f["start"]))
            if starts > 0:
                more = more[:starts]
            if more:
                runs += 1
                finished += len(more)
            lower = [f for f in more if f["score"] < slack * kept["score"]]
            if lower:
                out = min(lower, key=lambda f: f["seam"])
        errors[name] = 100 * out["direct_mean"]
        if out is not kept:
            changed.append((name, 100 * kept["direct_mean"], errors[name]))
    return errors, changed, runs, finished


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--base", required=True, help="a default run (`shapecorr bench`)")
    ap.add_argument("--all", required=True, help="the same pairs with `--final-candidates 8`")
    ap.add_argument("--seam", default="0.5,0.4,0.3,0.25,0.2,0.15,0.1", help="thresholds, comma-separated")
    ap.add_argument("--orientation", type=float, default=0.92)
    ap.add_argument("--starts", type=int, default=2)
    ap.add_argument("--slack", type=float, default=1.05)
    args = ap.parse_args()
    try:
        seams = [float(x) for x in args.seam.split(",")]
    except ValueError:
        raise SystemExit(f"--seam {args.seam}: comma-separated numbers")
    base, every = load(args.base), load(args.all)
    missing = [n for n in base if n not in every]
    if missing:
        raise SystemExit(f"{args.all}: {len(missing)} pairs of {args.base} are missing ({missing[0]}, ...)")
    for n, pair in every.items():
        if n in base and not pair.get("finals"):
            raise SystemExit(f"{args.all}/pairs/{n}.json: no finals (run it with --final-candidates 8)")
    default = {n: 100 * kept_final(n, p, args.base)["direct_mean"] for n, p in base.items()}
    print(f"{args.base}, {len(base)} pairs: kept maps before the polish {statistics.mean(default.values()):.3f}, above 5: {sum(v > 5 for v in default.values())}")
    print(f"orientation below {args.orientation}, at most {args.starts} starts (0: all), slack {args.slack}")
    print("| seam above | mean x100 | pairs above 5 | pairs where it runs | maps finished | changed by more than 0.5 |")
    print("|---|---|---|---|---|---|")
    for s in seams:
        errors, changed, runs, finished = replay(base, every, s, args.orientation, args.starts, args.slack)
        big = ", ".join(f"{n} {x:.2f} -> {y:.2f}" for n, x, y in changed if abs(x - y) > 0.5)
        print(f"| {s:g} | {statistics.mean(errors.values()):.3f} | {sum(v > 5 for v in errors.values())} | {runs} | {finished} | {big or '-'} |")


if __name__ == "__main__":
    main()
