#!/usr/bin/env bash
# The compose cluster suite: builds the images, brings up a learner and 2 actors, trains 3
# iterations, kills one actor container in the middle of an iteration and checks that training goes
# on and the actor rejoins, restarts the learner container and checks that it resumes from its
# checkpoint and the actors reconnect by themselves, evaluates the run's latest checkpoint on the
# evaluator container through the CLI client, then tears everything down.
set -euo pipefail
cd "$(dirname "$0")"
project=thermoloco-suite
source ./suite-env.sh
compose() { docker-compose -p "$project" -f docker-compose.yml "$@"; }
cleanup() { compose down -v >/dev/null 2>&1 || true; rm -rf "$work"; }
trap cleanup EXIT

bash build-images.sh
compose up -d --scale actor=2

iterations() { compose exec -T learner sh -c 'cat /data/run/metrics.jsonl 2>/dev/null | wc -l' | tr -d '\r '; }
actors_of_last() { compose exec -T learner sh -c 'tail -n 1 /data/run/metrics.jsonl' | sed -n 's/.*"actors":\([0-9]*\).*/\1/p'; }
show_failure() { compose logs --tail 50; }

wait_until "3 iterations" 180 at_least 3
echo "ok: 3 iterations"
victim=$(compose ps -q actor | sed -n 1p)
before=$(iterations)
docker kill "$victim" >/dev/null
wait_until "training after the actor kill" 60 at_least $((before + 2))
echo "ok: training goes on without the killed actor"
compose up -d --scale actor=2 >/dev/null
wait_until "the actor rejoining" 60 both_actors
echo "ok: the actor rejoined"
before=$(iterations)
compose restart learner >/dev/null
wait_until "the resumed learner" 120 at_least $((before + 2))
# Captured first: `compose logs | grep -q` fails under pipefail when grep's early exit SIGPIPEs
# docker-compose (that is how this check once failed in CI with a learner that had resumed).
learner_logs=$(compose logs --no-color learner)
grep -q "resuming" <<<"$learner_logs" || { echo "FAILED: the learner did not resume from a checkpoint"; exit 1; }
# No iteration counted twice: the iteration numbers of the metrics log are 1, 2, 3, ... in order.
logged=$(compose exec -T learner sh -c 'cat /data/run/metrics.jsonl' | sed -n 's/.*"iteration":\([0-9]*\).*/\1/p')
expected=$(seq 1 "$(wc -l <<<"$logged")")
[ "$logged" = "$expected" ] || { echo "FAILED: iterations logged out of order or twice: $(tr '\n' ' ' <<<"$logged")"; exit 1; }
echo "ok: no iteration counted twice"
wait_until "the actors reconnecting" 60 both_actors
echo "ok: the learner resumed and the actors reconnected"

# The evaluator beside the learner: the CLI client in the learner container evaluates the run's
# newest checkpoint over gRPC.
client() { compose exec -T learner /opt/thermoloco/bin/thermoloco eval "$@" --server http://evaluator:50052 --token-file /run/secrets/thermoloco_token; }
listed() { local out; out=$(client policies 2>/dev/null) || return 1; grep -q "| latest | nominal" <<<"$out"; }
wait_until "the evaluator listing the run's latest checkpoint" 60 listed
walk=$(client walk --policy latest --robots 1 --out /tmp/walk 2>/dev/null)
grep -q '"mean_speed_error"' <<<"$walk" || { echo "FAILED: the evaluator's walking check: $walk"; exit 1; }
echo "ok: the evaluator evaluated the run's latest checkpoint"
