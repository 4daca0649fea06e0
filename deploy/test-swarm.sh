#!/usr/bin/env bash
# The swarm suite: the compose cluster's own file deployed with `docker stack deploy` on a one-node
# Docker Swarm (made here with `docker swarm init` when the engine is in none, and left again
# afterwards). A learner and 2 actors train; one actor container is killed and the swarm's restart
# policy brings it back while training goes on; the learner is restarted (`docker service update
# --force`) and resumes from its checkpoint, and the actors reconnect by themselves. The images are
# the compose suite's (`build-images.sh`).
set -euo pipefail
cd "$(dirname "$0")"
stack=thermoloco-swarm
source ./suite-env.sh

made_swarm=false
if [ "$(docker info --format '{{.Swarm.LocalNodeState}}')" != "active" ]; then
    docker swarm init --advertise-addr 127.0.0.1 >/dev/null
    made_swarm=true
fi
node=$(docker info --format '{{.Swarm.NodeID}}')
docker node update --label-add thermoloco.checkpoints=true "$node" >/dev/null
cleanup() {
    docker stack rm "$stack" >/dev/null 2>&1 || true
    # The stack's containers and network go away asynchronously; its volumes only after them.
    for _ in $(seq 1 60); do
        [ -z "$(docker ps -aq -f "label=com.docker.stack.namespace=$stack")" ] && break
        sleep 0.5
    done
    docker volume rm "${stack}_checkpoints" "${stack}_results" >/dev/null 2>&1 || true
    if $made_swarm; then docker swarm leave --force >/dev/null 2>&1 || true; fi
    rm -rf "$work"
}
trap cleanup EXIT

bash build-images.sh
docker stack deploy -c docker-compose.yml "$stack" >/dev/null

containers_of() { docker ps -q -f "label=com.docker.swarm.service.name=${stack}_$1"; }
learner_exec() {
    local container
    container=$(containers_of learner | head -n 1)
    [ -n "$container" ] || return 1
    docker exec "$container" sh -c "$1"
}
iterations() { learner_exec 'cat /data/run/metrics.jsonl 2>/dev/null | wc -l' 2>/dev/null | tr -d '\r ' || echo 0; }
actors_of_last() { learner_exec 'tail -n 1 /data/run/metrics.jsonl' 2>/dev/null | sed -n 's/.*"actors":\([0-9]*\).*/\1/p'; }
show_failure() {
    docker stack ps --no-trunc "$stack" || true
    docker service logs --tail 50 "${stack}_learner" 2>&1 || true
}

wait_until "3 iterations" 240 at_least 3
echo "ok (swarm): 3 iterations with 2 actor replicas"
victim=$(containers_of actor | head -n 1)
before=$(iterations)
docker kill "$victim" >/dev/null
wait_until "training after the actor kill" 60 at_least $((before + 2))
echo "ok (swarm): training goes on without the killed actor"
wait_until "the swarm restarting the actor" 90 both_actors
echo "ok (swarm): the restart policy brought the actor back and it rejoined"
old_learner=$(containers_of learner | head -n 1)
docker service update --force --detach "${stack}_learner" >/dev/null
replaced() { local now; now=$(containers_of learner | head -n 1); [ -n "$now" ] && [ "$now" != "$old_learner" ]; }
wait_until "the swarm replacing the learner's container" 120 replaced
before=$(iterations)
wait_until "the resumed learner" 180 at_least $((before + 2))
learner_logs=$(docker service logs --raw "${stack}_learner" 2>&1)
grep -q "resuming" <<<"$learner_logs" || { echo "FAILED: the learner did not resume from a checkpoint"; exit 1; }
wait_until "the actors reconnecting" 90 both_actors
echo "ok (swarm): the learner resumed from its checkpoint and the actors reconnected"
