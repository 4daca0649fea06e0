"""Residual-stage curves of a thermoloco run: mean reward per step, track_lin_frac, the hottest
motor's mean temperature, the residual's RMS action by the hottest motor's temperature (the
paper's Fig. 9 bins), the adaptive learning rate, the update's mean KL, the critic's explained
variance and the policy's action std, against iterations; track_lin_frac as the mean of the last
10 iterations.
An MTP run has no residual: its RMS panel stays empty.

    python plot_residual.py --out residual.png --run NAME=PATH/metrics.jsonl [--run ...]
"""
from __future__ import annotations

import argparse
import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from plot_curves import trailing_mean  # noqa: E402  (the script's folder is on sys.path)

BINS = ["below 50 C", "50-60 C", "above 60 C"]


def load(path: str) -> dict[str, list]:
    columns: dict[str, list] = {"iteration": [], "reward": [], "track": [], "hottest": [], "lr": [], "kl": [], "explained": [], "std": []}
    columns.update({name: [] for name in BINS})
    for line in open(path):
        row = json.loads(line)
        thermal = row.get("thermal")
        if thermal is None:
            continue
        columns["iteration"].append(row["iteration"])
        columns["reward"].append(row["mean_reward"])
        columns["track"].append(row["track_lin_frac"])
        columns["hottest"].append(thermal["mean_hottest_c"])
        columns["lr"].append(row["update"]["learning_rate"])
        columns["kl"].append(row["update"]["kl"])
        columns["explained"].append(row["update"].get("explained_variance", float("nan")))
        columns["std"].append(row.get("action_std", float("nan")))
        for name, value in zip(BINS, thermal["residual_rms_by_hottest"]):
            columns[name].append(float("nan") if value is None else value)
    columns["track"] = trailing_mean(columns["track"])
    return columns


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", required=True)
    parser.add_argument("--run", action="append", required=True, metavar="NAME=PATH")
    parser.add_argument("--title", default="residual stage")
    args = parser.parse_args()
    figure, axes = plt.subplots(2, 4, figsize=(22, 7), squeeze=False)
    for spec in args.run:
        name, path = spec.split("=", 1)
        columns = load(path)
        x = columns["iteration"]
        colour = axes[0][0].plot(x, columns["reward"], label=name)[0].get_color()
        axes[0][1].plot(x, columns["track"], label=name, color=colour)
        axes[1][0].plot(x, columns["hottest"], label=name, color=colour)
        for bin_name, style in zip(BINS, [":", "--", "-"]):
            if all(value != value for value in columns[bin_name]):
                continue  # no residual (an MTP run): no line, no legend entry
            axes[1][1].plot(x, columns[bin_name], style, color=colour, label=f"{name}: hottest {bin_name}")
        axes[0][2].plot(x, columns["lr"], label=name, color=colour)
        axes[1][2].plot(x, columns["kl"], label=name, color=colour)
        axes[0][3].plot(x, columns["explained"], label=name, color=colour)
        axes[1][3].plot(x, columns["std"], label=name, color=colour)
    axes[0][2].set_yscale("log")
    axes[1][2].set_yscale("log")
    labels = ["mean reward per step", "track_lin_frac (last 10 iterations)", "hottest motor, mean C",
              "residual RMS action", "learning rate", "update's mean KL", "critic's explained variance",
              "action std (the residual's, in the residual stage)"]
    panels = [axes[0][0], axes[0][1], axes[1][0], axes[1][1], axes[0][2], axes[1][2], axes[0][3], axes[1][3]]
    for axis, label in zip(panels, labels):
        axis.set_ylabel(label)
        axis.grid(alpha=0.3)
    for axis in axes[-1]:
        axis.set_xlabel("iteration")
    axes[0][0].legend()
    axes[1][1].legend(fontsize=8)
    figure.suptitle(args.title)
    figure.tight_layout()
    figure.savefig(args.out, dpi=110)


if __name__ == "__main__":
    main()
