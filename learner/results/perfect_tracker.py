"""Promotion and demotion shares of the terrain rule for a robot that tracks its command exactly.

Kinematics only: the body velocity equals the command (vx, vy in the base frame, yaw rate), the
command is drawn at 0 s and 10 s of a 20 s episode (vx, vy ~ U[-1, 1], zeroed under 0.2 m/s), the
yaw rate either drawn from U[-2, 2] (direct) or steered as clip(0.5 * wrap(target - heading), -2, 2)
to a target heading ~ U[-pi, pi] (heading mode), or, with a heading share between 0 and 1, steered
in that share of the resamples and drawn in the rest (`commands.heading_share`). Rule: up if the end is > 4 m from the start; down
if not up and the distance is below |final planar command| * 20 s * 0.5.
"""
import math, random, sys, json

def episode(rng, heading_share, vx_range=1.0, dt=0.02, length_s=20.0, resample_s=10.0):
    """One episode; `heading_share` 0 draws every yaw rate, 1 steers every resample to a heading."""
    x = y = yaw = 0.0
    steps = int(round(length_s / dt)); every = int(round(resample_s / dt))
    for step in range(steps):
        if step % every == 0:
            vx, vy = rng.uniform(-vx_range, vx_range), rng.uniform(-1, 1)
            if math.hypot(vx, vy) < 0.2: vx = vy = 0.0
            # Shares of 0 and 1 draw nothing here, so their figures stay those of the pure modes.
            heading_mode = heading_share >= 1.0 or (heading_share > 0.0 and rng.random() < heading_share)
            if heading_mode: target = rng.uniform(-math.pi, math.pi)
            else: rate = rng.uniform(-2, 2)
        if heading_mode:
            err = (target - yaw + math.pi) % (2 * math.pi) - math.pi
            rate = max(-2.0, min(2.0, 0.5 * err))
        c, s = math.cos(yaw), math.sin(yaw)
        x += (c * vx - s * vy) * dt; y += (s * vx + c * vy) * dt; yaw += rate * dt
    distance = math.hypot(x, y)
    up = distance > 4.0
    down = (not up) and distance < math.hypot(vx, vy) * length_s * 0.5
    return distance, up, down

def stationary_mean_level(up, down, levels=10, sweeps=20000):
    """Mean level of the rule's chain if every episode moves up or down with these shares: past the
    top level a random level in 0..levels-1 (legged_gym), never below 0."""
    p = [1.0 / levels] * levels
    for _ in range(sweeps):
        q = [0.0] * levels
        for level, mass in enumerate(p):
            stay = 1.0 - up - down
            q[level] += mass * stay
            q[max(level - 1, 0)] += mass * down
            if level + 1 >= levels:
                for other in range(levels): q[other] += mass * up / levels
            else:
                q[level + 1] += mass * up
        p = q
    return sum(level * mass for level, mass in enumerate(p))

def main():
    """Prints the shares for 20,000 episodes (or argv[1]) per command mode and vx range, seed 0."""
    rng = random.Random(0); n = int(sys.argv[1]) if len(sys.argv) > 1 else 20000
    out = {}
    names = {0.0: "direct", 1.0: "heading"}
    for share in (0.0, 1.0):
        for vx_range in (1.0, 2.0):
            row = shares(rng, share, vx_range, n)
            out[f"{names[share]}_vx{vx_range:g}"] = row
    for share in (0.5, 0.75, 0.9):
        out[f"heading_share{share:g}_vx1"] = shares(rng, share, 1.0, n)
    print(json.dumps(out, indent=1))

def shares(rng, share, vx_range, n):
    """Promotion and demotion shares, distances and the chain's mean level over `n` episodes."""
    rows = [episode(rng, share, vx_range) for _ in range(n)]
    d = sorted(r[0] for r in rows)
    row = {"promoted": sum(r[1] for r in rows) / n, "demoted": sum(r[2] for r in rows) / n,
           "median_distance_m": d[n // 2], "mean_distance_m": sum(d) / n}
    row["stationary_mean_level"] = stationary_mean_level(row["promoted"], row["demoted"])
    return row

main()
