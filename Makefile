# thermoloco: fresh-machine entry points. `make train` runs the main job, `make test` the tests.
# Both install what they need themselves: `make setup` fetches libtorch (the PyPI torch wheel) once
# into a cache folder outside the clone and links it as .libtorch (see .cargo/config.toml).

CARGO ?= cargo
PYTHON ?= python3
TORCH_VERSION := 2.11.0
TORCH_CACHE ?= $(HOME)/.cache/thermoloco/torch-$(TORCH_VERSION)

.PHONY: setup train test test-unit test-slow test-cluster python-client kubectl bench bench-ppo demo fmt lint clippy

## libtorch for tch 0.24: torch==2.11.0 from PyPI (the CUDA 13.0 build; CPU by default), installed
## once per machine into $(TORCH_CACHE) and reused by every clone.
setup:
	@if [ ! -f "$(TORCH_CACHE)/torch/lib/libtorch.so" ]; then \
		echo "installing torch==$(TORCH_VERSION) into $(TORCH_CACHE) (one time, ~5 GB)"; \
		rm -rf "$(TORCH_CACHE).partial"; \
		$(PYTHON) -m pip install --quiet --disable-pip-version-check --target "$(TORCH_CACHE).partial" torch==$(TORCH_VERSION) && \
		mv "$(TORCH_CACHE).partial" "$(TORCH_CACHE)"; \
	fi
	@ln -sfn "$(TORCH_CACHE)/torch" .libtorch

## The main job: the laptop pipeline (nominal, residual, MTP), resuming from runs/laptop/<stage>/.
train: setup
	$(CARGO) run --release -p thermoloco-learner --bin thermoloco -- train --preset laptop --stage all

## The env demo: 64 robots standing on the rough grid, then trotting (scripted) on flat ground.
demo:
	$(CARGO) run --release -p thermoloco-envs --example stand

## Every test: unit tests, then the slower suites (minutes), then the docker-compose cluster suite.
test: setup test-unit test-slow test-cluster

## Tests run one at a time and with MKL's strict reproducibility mode: the exact-resume test compares
## weights bit for bit, which concurrent tests (libtorch's process-wide settings) and MKL's
## alignment-dependent kernels could otherwise disturb.
test-unit: setup
	MKL_CBWR=AUTO,STRICT $(CARGO) test --release --workspace --exclude thermoloco-tests -- --test-threads=1

## The Python client of the Evaluator (proto/python), tensorboard, onnxruntime, mujoco, rerun-sdk and kubernetes-validate
## (the event-file, export, sim2sim, replay and manifest tests), installed into target/py-venv with the
## grpcio-tools that generated it; fails when the generated code no longer matches the proto.
PY_VENV ?= target/py-venv
python-client:
	@[ -x $(PY_VENV)/bin/python ] || $(PYTHON) -m venv $(PY_VENV)
	$(PY_VENV)/bin/pip install --quiet --disable-pip-version-check grpcio-tools==1.86.0 tensorboard==2.22.0 onnxruntime==1.24.4 mujoco==4.0.1 rerun-sdk==0.36.3 kubernetes-validate==1.37.0 ./proto/python
	PYTHON=$(abspath $(PY_VENV))/bin/python bash proto/python/generate.sh --check

## The slower suites (fault and evaluation tests start the real `thermoloco`, `thermoloco-actor`,
## `thermoloco-evaluator` binaries and the Python client); the binaries are built with replays
## (cargo feature `replay`), whose unit tests run here too.
test-slow: setup python-client kubectl
	$(CARGO) build --release --bins --features thermoloco-learner/replay
	$(CARGO) test --release -p thermoloco-eval --features replay --lib replay
	$(CARGO) test --release -p thermoloco-tests -- --test-threads=1

## The cluster suites: images from host binaries (base image made locally once), a learner and 2 actor
## containers; kill an actor, restart the learner, check training goes on and resumes; with
## docker-compose, then the same file with `docker stack deploy` on a one-node Docker Swarm.
test-cluster: setup
	bash deploy/test-cluster.sh
	bash deploy/test-swarm.sh

## kubectl renders the Kubernetes manifests in the manifest test; where the machine has none,
## Debian's kubernetes-client provides it.
kubectl:
	@command -v kubectl >/dev/null || { apt-get update -qq && apt-get install -y -qq kubernetes-client; }

BENCH_VENV ?= target/bench-venv

$(BENCH_VENV)/bin/python:
	python3 -m venv $(BENCH_VENV)
	$(BENCH_VENV)/bin/pip install --quiet mujoco==4.0.1

## The env benchmark; with MUJOCO_MODEL=path/to/mujoco_a1.xml it runs MuJoCo side by side
## (installing the `mujoco` wheel into target/bench-venv first).
bench: $(if $(MUJOCO_MODEL),$(BENCH_VENV)/bin/python,)
	$(CARGO) run --release -p thermoloco-envs --bin envs-bench -- --json target/envs-bench.json \
		$(if $(MUJOCO_MODEL),--mujoco-model $(MUJOCO_MODEL) --python $(BENCH_VENV)/bin/python,)

## The PPO-update benchmark side by side with rsl_rl (installs rsl-rl-lib into target/bench-venv).
bench-ppo: setup $(BENCH_VENV)/bin/python
	$(BENCH_VENV)/bin/pip install --quiet --no-deps rsl-rl-lib==5.5.1 tensordict==0.15.7 cloudpickle orjson \
		packaging importlib_metadata zipp pyvers GitPython gitdb smmap
	$(BENCH_VENV)/bin/pip install --quiet tensorboard
	$(CARGO) run --release -p thermoloco-learner --bin thermoloco -- bench ppo --json target/bench-ppo.json \
		--compare-rsl-rl --python $(BENCH_VENV)/bin/python

fmt:
	$(CARGO) fmt --all

## Lints: formatting, then clippy with every warning an error (missing_docs on public items is one,
## through [workspace.lints]), then that the crates an evaluator or actor builds from link no libtorch.
lint: setup
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --release --workspace --all-targets -- -D warnings
	$(CARGO) clippy --release -p thermoloco-eval -p thermoloco-learner --all-targets --features thermoloco-learner/replay -- -D warnings
	@for crate in thermoloco-core thermoloco-eval thermoloco-service thermoloco-actor; do \
		if $(CARGO) tree -p $$crate -e normal,build --prefix none | grep -qE '^(tch|torch-sys) '; then \
			echo "$$crate must not depend on libtorch"; exit 1; \
		fi; \
	done; echo "core, eval, service and actor link no libtorch"

clippy: setup
	$(CARGO) clippy --release --workspace --all-targets -- -D warnings
