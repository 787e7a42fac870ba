#!/usr/bin/env python3
"""Replays rules of the reverse check's seam trigger (step 9 of "Dense map" in the README)
offline, on runs that matched pairs both ways.

Usage:
    shapecorr bench --reverse-seam inf --out BASE          (the pipeline without the seam
        trigger; the same with --dataset ../shared/data/FAUST_5k)
    shapecorr bench --pairs LIST --reverse-residual 0 --out RUN   (LIST: every pair of BASE
        whose kept map's seam may be above the thresholds to replay)
    bench/replay_reverse.py --base BASE RUN [--rule SEAM,SLACK ...]

In RUN every listed pair is matched B to A too; its `reverse` report holds both maps' terms
(distortion at the repair samples, orientation agreement, WKS residual, seam, final score)
and `shapecorr bench` scores the inverted map against the truth (`reverse.direct_mean`). A
rule only chooses between the kept map (BASE's) and the inverted map (RUN's), so its errors
follow exactly:
- the residual trigger keeps its own rule, at the threshold BASE was made with: where BASE
  took the inverted map, it stays;
- otherwise the inverted map is taken when the kept map's seam is above SEAM and the inverted
  map's final score is below SLACK times the kept map's (`--reverse-seam SEAM`; the default,
  0.5,1, is `shapecorr`'s).
This mirrors `correspond` in crates/shapecorr/src/correspond.rs; replaying the default rule
must give the errors of a full run with the default options (checked on the README's runs:
`rs-tos`, `rs-fau` against `fa`/`slk` with `rvs-tos`, `rvs-fau`).

Prints, per rule, the mean direct error x100 over BASE's pairs, the pairs above 5, the pairs
where the check would run and the pairs whose map changes. Pairs of BASE that are missing
from RUN but whose kept seam is above SEAM are named: the replay cannot decide them.
"""
import argparse
import statistics

from common import bench_pairs


def load(run):
    """RUN's per-pair records by pair (A, B)."""
    return {(d["a"], d["b"]): d for d in bench_pairs(run)}


def kept_seam(pair):
    """Seam of the kept map after the transport polish (what the check tests)."""
    p = pair.get("polish")
    if p:
        return p["seam_after"] if p["accepted"] else p["seam_before"]
    return max((f["seam"] for f in pair.get("finals") or [] if f.get("kept")), default=0.0)


def score(r, which):
    """The final score of the kept or the inverted map (`score_kept`, `score_reversed`; for
    reports that predate those fields, computed from their terms with the default powers:
    distortion over orientation^4, times residual^3, times max(seam, 0.5)^0.5)."""
    if ("score_" + which) in r:
        return r["score_" + which]
    d, o, res, s = (r[t + "_" + which] for t in ("distortion", "orientation", "residual", "seam"))
    return d / max(o, 1e-3) ** 4 * max(res, 1e-300) ** 3 * max(s, 0.5) ** 0.5


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run", nargs="+", help="runs made with --reverse-residual 0 (merged)")
    ap.add_argument("--base", action="append", required=True, help="runs without the seam trigger (merged; later ones win)")
    ap.add_argument("--rule", action="append", default=None, help="SEAM,SLACK (default 0.5,1)")
    a = ap.parse_args()
    base = {}
    for b in a.base:
        base.update(load(b))
    both = {}
    for r in a.run:
        both.update(load(r))
    rules = [tuple(float(x) for x in r.split(",")) for r in (a.rule or ["0.5,1"])]
    for seam_t, slack in rules:
        errors, runs, changed, missing = [], 0, [], []
        for key, b in sorted(base.items()):
            e = b["dense"]["direct"]["mean"] * 100
            r = (both.get(key) or {}).get("reverse")
            if r is None:
                if kept_seam(b) > seam_t:
                    missing.append("%s -> %s" % key)
                errors.append(e)
                continue
            if r["seam_kept"] > seam_t or (b.get("reverse") is not None):
                runs += 1
            base_took = b.get("reverse") is not None and b["reverse"]["accepted"]
            takes = r["seam_kept"] > seam_t and score(r, "reversed") < slack * score(r, "kept")
            if takes and not base_took:
                new = r["direct_mean"] * 100
                changed.append("%s -> %s %.2f -> %.2f" % (key[0], key[1], e, new))
                e = new
            errors.append(e)
        print("seam > %g, score below %g times: mean %.3f, pairs above 5: %d, check runs on %d of %d pairs, %d changed"
              % (seam_t, slack, statistics.mean(errors), sum(x > 5 for x in errors), runs, len(errors), len(changed)))
        for c in changed:
            print("   ", c)
        if missing:
            print("    not in RUN though their seam is above %g (kept as in BASE): %s" % (seam_t, ", ".join(missing)))


if __name__ == "__main__":
    main()
