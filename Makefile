# ferlctl: every target sets up .venv on first use (idempotent, quick afterwards).
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
OUT ?= build/demo

.PHONY: setup demo test test-slow fuzz lint bench experiments clean
setup: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet torch==2.13.0
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	bash examples/demo.sh $(OUT)

test: $(STAMP)
	bash scripts/ensure-browser.sh
	$(BIN)/lint-imports
	$(BIN)/python -m pytest

# the slow ones: batches through make and a one-node Slurm cluster, whole simulated sessions
test-slow: $(STAMP)
	$(BIN)/python -m pytest -m slow

# the long sweeps: damaged recordings, then damaged artefacts of every kind (Hypothesis profile "long", every
# reader, slow ones too; SEED=N for another seed, the same seed reruns the same mutations)
fuzz: $(STAMP)
	$(BIN)/python -m tests.recordings.damage --runs 360 --workdir build/fuzz
	FERLCTL_PROPERTIES=long FERLCTL_PROPERTIES_SEED=$(or $(SEED),28) FERLCTL_SLOW_TESTS=1 \
	    $(BIN)/python -m pytest tests/properties -p no:cacheprovider

lint: $(STAMP)
	$(BIN)/ruff check ferlctl tests benchmarks
	$(BIN)/mypy
	$(BIN)/lint-imports

experiments: $(STAMP)
	$(MAKE) $(batch_jobs) -f examples/experiments.mk $(filter-out experiments,$(MAKECMDGOALS))

bench: $(STAMP)
	$(BIN)/python -m benchmarks

clean:
	rm -rf build

# Batches (experiments/README.md). Variables on the command line (RUNS, SEEDS, TRACES, EPOCHS,
# CONFIG, LAUNCH, ...) and -j reach experiments/paper.mk. Without -j they run BATCH_JOBS trainings
# at a time, one torch thread each (one per core: 1.3x faster here than one run of two worker
# processes at a time), each run's output shown when it ends.
PAPER_MK := experiments/paper.mk
BATCH_JOBS ?= $(shell nproc 2>/dev/null || echo 1)
batch_jobs = $(if $(filter -j%,$(MAKEFLAGS)),,-j$(BATCH_JOBS) --output-sync=target)
.PHONY: paper-features paper-36d paper-rewards paper-list-targets slurm-up slurm-down slurm-array
paper-features: $(STAMP)
	$(MAKE) $(batch_jobs) -f $(PAPER_MK) paper-features

paper-36d: $(STAMP)
	$(MAKE) $(batch_jobs) -f $(PAPER_MK) paper-36d

paper-rewards: $(STAMP)
	$(MAKE) $(batch_jobs) -f $(PAPER_MK) paper-rewards

paper-list-targets:
	@$(MAKE) -s --no-print-directory -f $(PAPER_MK) list-targets

slurm-up:
	bash scripts/slurm-up.sh

slurm-down:
	bash scripts/slurm-down.sh

# writes $(RUNS)/slurm/paper.sbatch (a job array over paper-list-targets); SUBMIT=1 submits it
slurm-array: $(STAMP)
	bash scripts/slurm-array.sh -f $(PAPER_MK) $(if $(SUBMIT),--submit) -o $(or $(RUNS),runs)/slurm $(MAKEOVERRIDES)
