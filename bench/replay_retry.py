#!/usr/bin/env python3
"""Replays retry rules of the dense stage offline on runs that finished every screened start.

Usage:
    shapecorr bench --final-candidates 5 --retry-orientation 0 --out RUN   (and the same with
        --dataset ../shared/data/FAUST_5k)
    bench/replay_retry.py RUN [RUN ...]
        [--rule THRESHOLD,MARGIN,STARTS,ORDER[,RATIO[,SEAM_POWER,SEAM_FLOOR,RESIDUAL_RATIO[,RETRY_SEAM]]] ...]

Such a run takes every distinct screened start to the full map in the order of the start
choice (step 4 of "Dense map" in the README) and scores each against the truth
(`finals[].direct_mean` in OUT/pairs/A-B.json). A retry rule only decides which of those maps
are finished and which is kept, so its errors can be computed from them exactly:
- the first start, plus the landmark-free one when the first has landmarks (`--free-final`);
- when the kept map's orientation agreement is below THRESHOLD, up to STARTS (0: all) of the
  other starts, in ORDER: `choice` (the start choice's) or `score` (screened distortion over
  screened orientation agreement to the fourth power), and of those only the ones whose screened
  score is below RATIO times the kept map's start's (`--retry-screen-ratio`; default inf: all);
- one of them replaces the kept map when its orientation agreement is above the kept one's
  by more than MARGIN, its WKS residual is at most RESIDUAL_RATIO (default 1) times the kept
  one's and its score is lower.
The score of each map is the run's (`finals[].score`) times max(seam, SEAM_FLOOR) to
SEAM_POWER (default 0: the run's score alone; `--final-seam-power`, `--final-seam-floor`), so
a run to replay seam rules on must be made with `--final-seam-power 0`. With RETRY_SEAM, the
retry also runs when the kept map's seam is above it (`--retry-seam`).
This mirrors `correspond` in crates/shapecorr/src/correspond.rs; replaying the rule a run was
made with must give its `dense` errors (checked on the README's runs).

Prints, per rule and run, the mean direct error x100 per class (pairs above 5 in brackets),
the finished starts per pair and the pairs retried.
"""
import argparse
import collections
import re
import statistics

from common import bench_pairs


def screened_score(pair, final):
    s = pair["screening"][final["start"]]
    return s["distortion"] / max(s["orientation_agreement"], 1e-3) ** 4


def replay(pair, threshold, margin, starts, order, ratio=float("inf"), seam_power=0.0, seam_floor=0.0, residual_ratio=1.0, retry_seam=float("inf")):
    """(direct error of the kept map, starts finished, retried) for one pair."""
    finals = pair["finals"]
    if not finals:
        # One start finished and no retry: the run's own map.
        return pair["dense"]["direct"]["mean"], 1, False

    def score(f):
        return f["score"] * (max(f["seam"], seam_floor) ** seam_power if seam_power else 1.0)

    n0 = 2 if finals[0]["start"] != 0 and len(finals) > 1 and finals[1]["start"] == 0 else 1
    best = min(finals[:n0], key=score)
    kept = best
    used, retried = n0, False
    if kept["orientation_agreement"] < threshold or kept.get("seam", 0.0) > retry_seam:
        more = list(finals[n0:])
        if order == "score":
            more.sort(key=lambda f: screened_score(pair, f))
        if starts > 0:
            more = more[:starts]
        more = [f for f in more if not screened_score(pair, f) >= ratio * screened_score(pair, kept)]
        retried = bool(more)
        used += len(more)
        for f in more:
            if (f["orientation_agreement"] > kept["orientation_agreement"] + margin
                    and not f["descriptor_residual"] > residual_ratio * kept["descriptor_residual"]
                    and score(f) < score(best)):
                best = f
    return best["direct_mean"], used, retried


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--rule", action="append", default=None,
                    help="THRESHOLD,MARGIN,STARTS,ORDER[,RATIO[,SEAM_POWER,SEAM_FLOOR,RESIDUAL_RATIO[,RETRY_SEAM]]] (ORDER: choice or score); repeatable")
    a = ap.parse_args()
    rules = a.rule or ["0.85,0,2,score", "0.85,0,2,score,1", "0.88,0,2,score,1"]
    for run in a.runs:
        pairs = bench_pairs(run)
        missing = [p["a"] + "-" + p["b"] for p in pairs if any("direct_mean" not in f for f in p["finals"])]
        if missing:
            raise SystemExit(f"{run}: finals without ground-truth errors ({missing[0]}, ...): run `shapecorr bench`")
        print(f"{run}: {len(pairs)} pairs")
        for rule in rules:
            fields = rule.split(",")
            if len(fields) not in (4, 5, 8, 9):
                raise SystemExit(f"--rule {rule}: THRESHOLD,MARGIN,STARTS,ORDER[,RATIO[,SEAM_POWER,SEAM_FLOOR,RESIDUAL_RATIO[,RETRY_SEAM]]]")
            t, m, s, o = fields[:4]
            ratio = float(fields[4]) if len(fields) >= 5 else float("inf")
            seam = dict(zip(("seam_power", "seam_floor", "residual_ratio", "retry_seam"), map(float, fields[5:])))
            if seam and any("seam" not in f for p in pairs for f in p["finals"]):
                raise SystemExit(f"{run}: finals without a seam (a run before the seam term): seam rules cannot be replayed")
            if o not in ("choice", "score"):
                raise SystemExit(f"--rule {rule}: ORDER must be choice or score")
            by_class = collections.defaultdict(list)
            used, retried = [], 0
            for p in pairs:
                e, u, r = replay(p, float(t), float(m), int(s), o, ratio, **seam)
                used.append(u)
                retried += r
                cls = re.sub(r"[0-9_]+$", "", p["a"])
                by_class[cls].append(100 * e)
                by_class["all"].append(100 * e)
            cells = " ".join(f"{c} {statistics.mean(v):.2f} ({sum(x > 5 for x in v)})"
                             for c, v in sorted(by_class.items(), key=lambda kv: (kv[0] == "all", kv[0])))
            print(f"  {rule}: {cells}; finished per pair {statistics.mean(used):.2f}; retried {retried}")


if __name__ == "__main__":
    main()
