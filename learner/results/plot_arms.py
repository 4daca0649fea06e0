"""Issue 18's learning-dynamics arms, compared at equal samples from the same start: per arm the
share of iterations whose adaptive learning rate ends at its floor, the mean minibatch KL, the mean
terrain level and track_lin_frac, as a table over the iterations all arms completed, and their
curves against samples.

    python plot_arms.py --out arms.png --arm NAME=PATH/metrics.jsonl [--arm ...] [--floor 1e-5]
"""
from __future__ import annotations

import argparse
import json


def load(path: str) -> list[dict]:
    return [json.loads(line) for line in open(path) if line.strip()]


def mean_known(values) -> float:
    """Mean of the values that are not None (an iteration whose ended episodes were all part-episodes
    after a resume logs track_lin_frac as null); nan when none is."""
    known = [value for value in values if value is not None]
    return sum(known) / len(known) if known else float("nan")


def summary(rows: list[dict], floor: float) -> dict[str, float]:
    count = len(rows)
    last = rows[-10:]
    return {
        "iterations": count,
        "samples_m": (rows[-1]["samples"] - rows[0]["samples"] + 51200) / 1e6 if rows else 0.0,
        "at_floor": sum(row["update"]["learning_rate"] <= floor * 1.0001 for row in rows) / max(count, 1),
        "mean_kl": sum(row["update"]["kl"] for row in rows) / max(count, 1),
        "mean_lr": sum(row["update"]["learning_rate"] for row in rows) / max(count, 1),
        "terrain_last10": sum(row["mean_terrain_level"] for row in last) / max(len(last), 1),
        "track_last10": mean_known(row["track_lin_frac"] for row in last),
        "vx_high": rows[-1]["lin_vel_x"][1] if rows else 0.0,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--arm", action="append", required=True, help="NAME=PATH/metrics.jsonl")
    parser.add_argument("--out", help="PNG of the curves (needs matplotlib)")
    parser.add_argument("--floor", type=float, default=1e-5, help="the rate floor (ppo.learning_rate_bounds[0])")
    args = parser.parse_args()
    arms = {}
    for spec in args.arm:
        name, path = spec.split("=", 1)
        arms[name] = load(path)
    common = min(len(rows) for rows in arms.values())
    print(f"| arm | iterations | samples (M) | share at the floor rate | mean rate | mean KL | terrain level (last 10) | track_lin_frac (last 10) | vx high |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, rows in arms.items():
        figures = summary(rows[:common], args.floor)
        print(
            f"| {name} | {figures['iterations']} | {figures['samples_m']:.2f} | {figures['at_floor'] * 100:.0f} % |"
            f" {figures['mean_lr']:.2e} | {figures['mean_kl']:.4f} | {figures['terrain_last10']:.2f} |"
            f" {figures['track_last10']:.3f} | {figures['vx_high']:.1f} |"
        )
    if not args.out:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    series = [
        (lambda row: row["update"]["learning_rate"], "learning rate", True),
        (lambda row: row["update"]["kl"], "mean minibatch KL", True),
        (lambda row: row["mean_terrain_level"], "mean terrain level", False),
        (lambda row: float("nan") if row["track_lin_frac"] is None else row["track_lin_frac"], "track_lin_frac", False),
    ]
    figure, axes = plt.subplots(1, len(series), figsize=(5 * len(series), 4))
    for axis, (value, label, log) in zip(axes, series):
        for name, rows in arms.items():
            samples = [row["samples"] / 1e6 for row in rows]
            axis.plot(samples, [value(row) for row in rows], label=name)
        axis.set_xlabel("samples (M)")
        axis.set_ylabel(label)
        if log:
            axis.set_yscale("log")
        axis.grid(alpha=0.3)
    axes[0].legend()
    figure.tight_layout()
    figure.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
