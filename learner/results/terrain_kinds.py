#!/usr/bin/env python3
"""Summarises metrics.jsonl's `terrain_kinds` over an iteration window: per tile kind, the whole
episodes that ended, their mean level, the share that fell, the mean distance and the falls by
reason (episode-weighted means over the window).

usage: terrain_kinds.py METRICS_JSONL FIRST LAST [--json OUT]
"""
import argparse
import collections
import json


def summarise(path, first, last):
    sums = collections.defaultdict(lambda: {"episodes": 0, "level": 0.0, "falls": 0.0, "distance": 0.0,
                                            "reasons": collections.Counter()})
    iterations = 0
    with open(path) as lines:
        for line in lines:
            log = json.loads(line)
            if not first <= log["iteration"] <= last or "terrain_kinds" not in log:
                continue
            iterations += 1
            for kind, stats in log["terrain_kinds"].items():
                entry = sums[kind]
                count = stats["episodes"]
                entry["episodes"] += count
                entry["level"] += stats["mean_level"] * count
                entry["falls"] += stats["fall_share"] * count
                entry["distance"] += stats["mean_distance_m"] * count
                entry["reasons"].update(stats.get("falls_by_reason", {}))
    kinds = {}
    for kind, entry in sorted(sums.items()):
        count = entry["episodes"]
        kinds[kind] = {
            "episodes": count,
            "mean_level": entry["level"] / count,
            "fall_share": entry["falls"] / count,
            "mean_distance_m": entry["distance"] / count,
            "falls_by_reason": dict(entry["reasons"]),
        }
    return {"metrics": path, "first": first, "last": last, "iterations": iterations, "kinds": kinds}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("metrics")
    parser.add_argument("first", type=int)
    parser.add_argument("last", type=int)
    parser.add_argument("--json", help="also write the summary here")
    args = parser.parse_args()
    summary = summarise(args.metrics, args.first, args.last)
    print(f"iterations {args.first}-{args.last} ({summary['iterations']} with terrain_kinds)")
    print("| kind | episodes | mean level | fall share | distance (m) | falls by reason |")
    print("|---|---|---|---|---|---|")
    for kind, stats in summary["kinds"].items():
        reasons = ", ".join(f"{name} {count}" for name, count in sorted(stats["falls_by_reason"].items()))
        print(f"| {kind} | {stats['episodes']} | {stats['mean_level']:.2f} | {stats['fall_share']:.2f} | "
              f"{stats['mean_distance_m']:.2f} | {reasons} |")
    if args.json:
        with open(args.json, "w") as out:
            json.dump(summary, out, indent=1)


if __name__ == "__main__":
    main()
