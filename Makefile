# Quick start: `make test` (installs into .venv and runs the suite), `make demo`.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: test test-slow lint format venv clean demo lab

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e ".[dev]"
	@touch $(STAMP)

venv: $(STAMP)

# The whole job on synthetic data (docs/demo.md): ~10 min on a 2-core CPU, GPU recipe on CUDA.
# Extra options: make demo DEMO_ARGS="--out /tmp/demo --fresh".
demo: $(STAMP)
	$(PY) -m paidvit demo $(DEMO_ARGS)

# The synthetic lab: full-SO(3) training for a wall-clock budget; re-run to continue.
BUDGET ?= 2h
lab: $(STAMP)
	$(PY) -m paidvit lab --budget $(BUDGET) $(LAB_ARGS)

test: $(STAMP)
	$(PY) -m pytest -q

test-slow: $(STAMP)
	$(PY) -m pytest -q -m "slow"

lint: $(STAMP)
	$(PY) -m ruff check src tests benchmarks
	$(PY) -m ruff format --check src tests benchmarks

format: $(STAMP)
	$(PY) -m ruff format src tests benchmarks
	$(PY) -m ruff check --fix src tests benchmarks

clean:
	rm -rf $(VENV) build dist src/*.egg-info
