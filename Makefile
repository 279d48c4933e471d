# Quick start: `make test` (installs into .venv and runs the suite), `make demo`.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: test test-slow lint format venv clean demo lab gpu-check

$(STAMP): pyproject.toml setup.py src/paidvit/data/_jpeg_region.c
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

# The GPU check (docs/benchmarks.md, "GPU check"): at most 8 minutes on one GPU, writes its
# docs section and benchmarks/results/gpu-check-*.json. On an image that already has CUDA
# PyTorch and the dependencies (no venv, no network): make gpu-check PY=python3
gpu-check: $(if $(filter command line,$(origin PY)),,$(STAMP))
	PYTHONPATH=$(CURDIR)/src$${PYTHONPATH:+:$$PYTHONPATH} $(PY) benchmarks/gpu_check.py --update-docs $(GPU_CHECK_ARGS)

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
