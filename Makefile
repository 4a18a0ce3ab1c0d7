# s3jax: every entry point a researcher uses. Variables: ENV, ALGO, STEPS, SEEDS, ARGS, RESUME.
PY      ?= .venv/bin/python
ENV     ?= antpush
ALGO    ?= s3
STEPS   ?=
SEEDS   ?= 0
RESUME  ?=
ARGS    ?=
SWEEP   ?=
RUN     ?=
RUNS    ?= $(RUN)

# The small default of the README's first command: S3 on AntPush, 20k steps on a CPU.
DEMO_ARGS = --config.num-envs 8 --config.learning-starts 2000 --config.num-eval-episodes 8 \
	--config.eval-every 5 --config.worker-updates-per-step 0.25

.PHONY: demo install test test-slow lint train sweep bench bench-train render figures table clean

install: .venv/.installed  ## virtual environment with the pinned dependencies and the dev tools

.venv/.installed: pyproject.toml
	python3 -m venv .venv
	.venv/bin/pip install -q --upgrade pip
	.venv/bin/pip install -q -e ".[dev]"
	touch $@

test: install  ## CPU test suite (what CI runs)
	$(PY) -m pytest -q -n 2 --dist loadfile --no-loadscope-reorder

test-slow: install  ## the long tests too
	$(PY) -m pytest -q -n 2 --dist loadfile --no-loadscope-reorder -m "slow or not slow"

lint:
	$(PY) -m ruff check s3jax envs_mjx experiments tests

demo: install  ## install, then train S3 on AntPush for 20k steps (CPU-sized)
	$(PY) -m s3jax.cli --env antpush --algo s3 --steps 20000 $(DEMO_ARGS)

train: install  ## make train ENV=antpush ALGO=s3 [STEPS=...] [SEEDS="0 1 2"] [RESUME=runs/<name>] [ARGS="--config.num-envs 64"]
	$(PY) -m s3jax.cli --env $(ENV) --algo $(ALGO) --seeds $(SEEDS) \
		$(if $(STEPS),--steps $(STEPS)) $(if $(RESUME),--resume $(RESUME)) $(ARGS)

sweep: install  ## make sweep ENV=antmaze SWEEP=experiments/sweeps/algos.yaml [STEPS=...]
	$(PY) experiments/sweep.py --env $(ENV) --sweep $(SWEEP) $(if $(STEPS),--steps $(STEPS)) $(ARGS)

bench: install  ## environment throughput table (GPU: see docs/benchmarks.md)
	$(PY) experiments/bench_envs.py $(ARGS)

bench-train: install
	$(PY) experiments/bench_train.py $(ARGS)

render: install  ## top-down picture of a task layout
	mkdir -p docs/figures
	$(PY) -m envs_mjx.render $(ENV) docs/figures/layout_$(ENV).png

figures: install  ## paper figures from a run directory: make figures RUN=runs/<name>
	$(PY) experiments/figures.py $(RUN)

table: install  ## Table 1 and its provenance as markdown: make table RUNS="runs/a runs/b" [ARGS=--merge]
	$(PY) experiments/table1.py $(RUNS) $(ARGS)

clean:
	rm -rf runs .pytest_cache .ruff_cache
