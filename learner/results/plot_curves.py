"""Learning curves of training runs side by side: track_lin_frac (mean of the last 10 iterations)
against wall time and against samples, one line per run.

    python plot_curves.py --out curves.png --run NAME=PATH [--run NAME=PATH ...]

PATH is a thermoloco run's metrics.jsonl or the MuJoCo + rsl_rl peer's progress.csv.
"""
from __future__ import annotations

import argparse
import csv
import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def load(path: str) -> tuple[list[float], list[float], list[float]]:
    wall, samples, frac = [], [], []
    if path.endswith(".jsonl"):
        for line in open(path):
            row = json.loads(line)
            wall.append(row["wall_time_s"])
            samples.append(row["samples"])
            frac.append(row["track_lin_frac"])
    else:
        for row in csv.DictReader(open(path)):
            wall.append(float(row["wall_s"]))
            samples.append(float(row["samples"]))
            frac.append(float(row["track_lin_frac"]) if row["track_lin_frac"] else None)
    return wall, samples, trailing_mean(frac)


def trailing_mean(values: list, window: int = 10) -> list[float]:
    """Mean of each value and the window - 1 before it, skipping missing ones (None)."""
    means = []
    for index in range(len(values)):
        present = [value for value in values[max(0, index - window + 1): index + 1] if value is not None]
        means.append(sum(present) / len(present) if present else float("nan"))
    return means


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", required=True)
    parser.add_argument("--run", action="append", required=True, metavar="NAME=PATH")
    parser.add_argument("--title", default="track_lin_frac (mean of the last 10 iterations)")
    args = parser.parse_args()
    figure, (by_time, by_samples) = plt.subplots(1, 2, figsize=(12, 4.5))
    for spec in args.run:
        name, path = spec.split("=", 1)
        wall, samples, frac = load(path)
        by_time.plot([value / 60 for value in wall], frac, label=name)
        by_samples.plot([value / 1e6 for value in samples], frac, label=name)
    for axis, label in [(by_time, "wall time, min"), (by_samples, "samples, millions")]:
        axis.set_xlabel(label)
        axis.set_ylabel("track_lin_frac")
        axis.axhline(0.5, color="grey", linewidth=0.5)
        axis.axhline(0.8, color="grey", linewidth=0.5)
        axis.grid(alpha=0.3)
        axis.legend()
    by_time.axvline(15, color="red", linewidth=0.5)
    by_time.axvline(60, color="red", linewidth=0.5)
    figure.suptitle(args.title)
    figure.tight_layout()
    figure.savefig(args.out, dpi=110)


if __name__ == "__main__":
    main()
