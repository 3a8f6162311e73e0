# ferlctl: every target sets up .venv on first use (idempotent, quick afterwards).
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
OUT ?= build/demo

.PHONY: setup demo test lint bench experiments clean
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
	$(BIN)/python -m pytest

fuzz: $(STAMP)
	$(BIN)/python -m tests.recordings.damage --runs 360 --workdir build/fuzz

lint: $(STAMP)
	$(BIN)/ruff check ferlctl tests benchmarks
	$(BIN)/mypy

experiments: $(STAMP)
	$(MAKE) -f examples/experiments.mk $(filter-out experiments,$(MAKECMDGOALS))

bench: $(STAMP)
	$(BIN)/python -m benchmarks

clean:
	rm -rf build
