"""Terrain-curriculum curves of thermoloco runs: mean terrain level, the upper end of the vx command
range and track_lin_frac (mean of the last 10 iterations), against wall time and against samples.

    python plot_terrain.py --out terrain.png --run NAME=PATH/metrics.jsonl [--run ...]

A resumed run's wall_time_s continues from its checkpoint, so one line covers every session.
"""
from __future__ import annotations

import argparse
import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from plot_curves import trailing_mean  # noqa: E402  (the script's folder is on sys.path)

SERIES = [
    ("mean_terrain_level", "mean terrain level"),
    ("vx_high", "vx command range, upper end, m/s"),
    ("track_lin_frac", "track_lin_frac (last 10 iterations)"),
]


def load(path: str) -> dict[str, list[float]]:
    columns: dict[str, list[float]] = {"wall": [], "samples": [], **{key: [] for key, _ in SERIES}}
    for line in open(path):
        row = json.loads(line)
        columns["wall"].append(row["wall_time_s"] / 60)
        columns["samples"].append(row["samples"] / 1e6)
        columns["mean_terrain_level"].append(row["mean_terrain_level"])
        columns["vx_high"].append(row["lin_vel_x"][1])
        columns["track_lin_frac"].append(row["track_lin_frac"])
    columns["track_lin_frac"] = trailing_mean(columns["track_lin_frac"])
    return columns


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", required=True)
    parser.add_argument("--run", action="append", required=True, metavar="NAME=PATH")
    parser.add_argument("--title", default="terrain curriculum")
    args = parser.parse_args()
    figure, axes = plt.subplots(len(SERIES), 2, figsize=(12, 3.2 * len(SERIES)), squeeze=False)
    for spec in args.run:
        name, path = spec.split("=", 1)
        columns = load(path)
        for row, (key, label) in enumerate(SERIES):
            for column, x_key in enumerate(["wall", "samples"]):
                axis = axes[row][column]
                axis.plot(columns[x_key], columns[key], label=name)
                axis.set_ylabel(label)
                axis.grid(alpha=0.3)
    for column, label in enumerate(["wall time, min", "samples, millions"]):
        axes[-1][column].set_xlabel(label)
    axes[0][0].legend()
    figure.suptitle(args.title)
    figure.tight_layout()
    figure.savefig(args.out, dpi=110)


if __name__ == "__main__":
    main()
