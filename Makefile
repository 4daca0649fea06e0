# thermoloco: fresh-machine entry points. `make train` runs the main job, `make test` the tests.
# Both build what they need themselves (the Rust toolchain is the machine's; nothing else is needed yet).

CARGO ?= cargo
THREADS ?= $(shell nproc)

.PHONY: train test test-unit test-slow bench demo fmt clippy

## The main job. Until the learner lands (issue 4) this is the env demo: 64 robots standing on the
## rough grid, then trotting (scripted) on flat ground, printing per-episode stats.
train: demo

demo:
	$(CARGO) run --release -p thermoloco-envs --example stand

## Every test: unit tests, then the slower fidelity suite (minutes).
test: test-unit test-slow

test-unit:
	$(CARGO) test --release --workspace --exclude thermoloco-tests

test-slow:
	$(CARGO) test --release -p thermoloco-tests -- --test-threads=1

BENCH_VENV ?= target/bench-venv

$(BENCH_VENV)/bin/python:
	python3 -m venv $(BENCH_VENV)
	$(BENCH_VENV)/bin/pip install --quiet mujoco==4.0.1

## The env benchmark; with MUJOCO_MODEL=path/to/mujoco_a1.xml it runs MuJoCo side by side
## (installing the `mujoco` wheel into target/bench-venv first).
bench: $(if $(MUJOCO_MODEL),$(BENCH_VENV)/bin/python,)
	$(CARGO) run --release -p thermoloco-envs --bin envs-bench -- --json target/envs-bench.json \
		$(if $(MUJOCO_MODEL),--mujoco-model $(MUJOCO_MODEL) --python $(BENCH_VENV)/bin/python,)

fmt:
	$(CARGO) fmt --all

clippy:
	$(CARGO) clippy --workspace --all-targets
