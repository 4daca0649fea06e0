"""Runs every scenario of the evaluator at a tiny size on one policy and prints, per scenario, the
result's files and the policy's report as one JSON line (the evaluation suite's Python check).

    python examples/every_scenario.py --server 127.0.0.1:50052 --token TOKEN --policy nlp
"""

import argparse
import json
import sys

import thermoloco_client

TINY = {
    "walk": {"robots": 2, "duration_s": 3.0},
    "long_horizon": {"robots": 2, "duration_s": 3.0},
    "step_commands": {"robots": 2, "duration_s": 1.0, "start_temperatures_c": [30.0]},
    "terrain_trials": {"trials": 2, "terrains": ["slope_course"], "start_temperatures_c": [58.0]},
    "long_course": {"robots": 2, "course_length_m": 6.0, "duration_s": 4.0},
}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--server", required=True)
    parser.add_argument("--token", required=True)
    parser.add_argument("--policy", default="nlp")
    parser.add_argument("--seed", type=int, default=3)
    args = parser.parse_args()
    client = thermoloco_client.connect(args.server, args.token)
    for scenario, parameters in TINY.items():
        result = client.evaluate(scenario, [args.policy], seed=args.seed, **parameters)
        report = thermoloco_client.reports(result)[args.policy]
        files = sorted(file.name for file in result.files)
        print(json.dumps({"scenario": scenario, "files": files, "report": report}))
    try:
        client.evaluate("dance", [args.policy])
    except Exception as error:  # grpc.RpcError: the status names the scenario
        print(json.dumps({"refused": str(error.code()), "details": error.details()}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
