# Sourced by the cluster suites (test-cluster.sh, test-swarm.sh): a work folder with a fresh token
# and a small training config, and the variables docker-compose.yml reads (sets `work`); the
# waiting helpers, on the suite's own `iterations`, `actors_of_last` and `show_failure`.
work=$(mktemp -d)
export THERMOLOCO_TOKEN_FILE=$work/token.txt
head -c 24 /dev/urandom | od -An -tx1 | tr -d ' \n' > "$THERMOLOCO_TOKEN_FILE"
export THERMOLOCO_ACTOR_ENVS=8
# A free host port for the evaluator (the suite must not collide with a cluster already up).
export THERMOLOCO_EVALUATOR_PORT=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
export THERMOLOCO_CONFIG_DIR=$work
cat > "$work/train.toml" <<'TOML'
run_dir = "/data/run"
threads = 1
checkpoint_every = 1
[env]
num_envs = 16
[env.terrain]
kind = "flat"
[ppo]
steps_per_env = 8
[curriculum]
terrain = false
[remote]
deadline_s = 5.0
heartbeat_interval_ms = 200
heartbeat_timeout_s = 2.0
TOML

wait_until() { # description, seconds, condition...
    local what=$1 limit=$2; shift 2
    for _ in $(seq 1 $((limit * 2))); do
        if "$@"; then return 0; fi
        sleep 0.5
    done
    echo "FAILED: $what"
    show_failure
    exit 1
}
at_least() { [ "$(iterations)" -ge "$1" ]; }
both_actors() { [ "$(actors_of_last)" = "2" ]; }
