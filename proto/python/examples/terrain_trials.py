"""Lists the evaluator's policies, runs the terrain-trials scenario (Fig. 7, Table II) and prints its tables.

    python examples/terrain_trials.py --server 127.0.0.1:50052 --token-file token.txt --policy nlp --trials 300
"""

import argparse
import sys

import thermoloco_client


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--server", required=True, help="evaluator address, host:port")
    parser.add_argument("--token", help="bearer token")
    parser.add_argument("--token-file", help="file holding the bearer token")
    parser.add_argument("--policy", action="append", required=True, help="a policy name (repeat to compare)")
    parser.add_argument("--trials", type=int, default=300, help="trials per terrain per start temperature")
    parser.add_argument("--terrain", action="append", default=[], help="stairs_course, slope_course (default both)")
    parser.add_argument("--start-c", type=float, action="append", default=[], help="start temperatures (default 30, 50, 58)")
    parser.add_argument("--steering", choices=["held", "lane"], default="held", help="yaw command: held at zero or the lane controller's")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", help="write the result's files into this folder")
    args = parser.parse_args()
    token = open(args.token_file).read().strip() if args.token_file else args.token
    if not token:
        parser.error("give --token or --token-file")
    client = thermoloco_client.connect(args.server, token)
    for policy in client.list_policies():
        print(f"{policy.name}: {policy.stage}, iteration {policy.iteration}, {policy.provenance}")

    def progress(message):
        print(f"{message.message}: {message.done} of {message.total}", file=sys.stderr)

    result = client.evaluate(
        "terrain_trials",
        args.policy,
        seed=args.seed,
        on_progress=progress,
        trials=args.trials,
        terrains=args.terrain,
        start_temperatures_c=args.start_c,
        steering=args.steering,
    )
    print(result.tables_md)
    if args.out:
        import os

        os.makedirs(args.out, exist_ok=True)
        for file in result.files:
            with open(os.path.join(args.out, os.path.basename(file.name)), "wb") as handle:
                handle.write(file.content)
    return 0


if __name__ == "__main__":
    sys.exit(main())
