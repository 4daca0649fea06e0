# A thermoloco cluster: one learner, N actors (`docker-compose up --scale actor=N`) and an
# evaluator serving the run's checkpoints (`thermoloco eval SCENARIO --server http://evaluator:50052`;
# from the host, on port ${THERMOLOCO_EVALUATOR_PORT:-50052}).
# Images: `bash deploy/build-images.sh`. Token: put a shared secret in deploy/token.txt.
# The training config is deploy/config/train.toml (or THERMOLOCO_CONFIG_DIR/train.toml); checkpoints live in the `checkpoints` volume, so a
# restarted learner resumes from its last one and the actors reconnect by themselves.
#
# The same file deploys on a Docker Swarm across hosts: `docker stack deploy -c docker-compose.yml
# thermoloco` (docker-compose ignores the `deploy` keys; the swarm ignores `restart` and
# `depends_on`). Label the node that keeps the checkpoints volume
# (`docker node update --label-add thermoloco.checkpoints=true NODE`): the learner and the
# evaluator run there. Without a registry, move the images to the other nodes with
# `docker save thermoloco-actor:dev | ssh NODE docker load`. `deploy/test-swarm.sh` runs it on a
# one-node swarm.
version: "3.7"

services:
  learner:
    image: thermoloco-learner:${THERMOLOCO_IMAGE_TAG:-dev}
    command:
      - learner
      - --listen
      - 0.0.0.0:50051
      - --config
      - /config/train.toml
      - --run-dir
      - /data/run
      - --token-file
      - /run/secrets/thermoloco_token
      - --metrics-listen
      - 0.0.0.0:9100
    environment:
      - RUST_LOG=${RUST_LOG:-info}
    # Prometheus scrape endpoint (http://learner:9100/metrics) for a Prometheus on this network.
    expose:
      - "9100"
    volumes:
      - checkpoints:/data
      - ${THERMOLOCO_CONFIG_DIR:-./config}:/config:ro
    secrets:
      - thermoloco_token
    restart: unless-stopped
    deploy:
      replicas: 1
      # The actors find the one learner by DNS: a virtual IP needs the kernel's ip_vs, which some
      # hosts (this project's CI machine among them) lack.
      endpoint_mode: dnsrr
      restart_policy:
        condition: any
      placement:
        constraints:
          - node.labels.thermoloco.checkpoints == true

  actor:
    image: thermoloco-actor:${THERMOLOCO_IMAGE_TAG:-dev}
    command:
      - --learner
      - http://learner:50051
      - --token-file
      - /run/secrets/thermoloco_token
      - --envs
      - "${THERMOLOCO_ACTOR_ENVS:-128}"
    environment:
      - RUST_LOG=${RUST_LOG:-info}
    secrets:
      - thermoloco_token
    depends_on:
      - learner
    restart: unless-stopped
    deploy:
      replicas: 2
      restart_policy:
        condition: any

  evaluator:
    image: thermoloco-evaluator:${THERMOLOCO_IMAGE_TAG:-dev}
    command:
      - --listen
      - 0.0.0.0:50052
      - --policies
      - /data/run
      - --token-file
      - /run/secrets/thermoloco_token
      - --results-dir
      - /results
      - --max-running
      - "${THERMOLOCO_EVALUATOR_MAX_RUNNING:-2}"
    environment:
      - RUST_LOG=${RUST_LOG:-info}
    ports:
      - "127.0.0.1:${THERMOLOCO_EVALUATOR_PORT:-50052}:50052"
    volumes:
      # The learner's checkpoints, read-only: `latest` is the run's newest.
      - checkpoints:/data:ro
      - results:/results
    secrets:
      - thermoloco_token
    restart: unless-stopped
    deploy:
      replicas: 1
      restart_policy:
        condition: any
      # Beside the learner: it reads the learner's checkpoints volume.
      placement:
        constraints:
          - node.labels.thermoloco.checkpoints == true

secrets:
  thermoloco_token:
    file: ${THERMOLOCO_TOKEN_FILE:-./token.txt}

volumes:
  checkpoints:
  results:
