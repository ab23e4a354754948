# The workspace's commands. `make demo` and `make test` are the README's two commands; both run
# the idempotent set-up first (scripts/setup.sh: a no-op in about a second when nothing changed).
SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
.DEFAULT_GOAL := help

VENV ?= .venv
PY := $(VENV)/bin/python
RUFF := $(VENV)/bin/ruff
# ruff over the code that exists (benchmarks/ may not exist yet in a checkout).
LINT_PATHS := $(wildcard src tests benchmarks scripts)
PYTEST_ARGS ?=
DEMO_DIR := demo_output

.PHONY: help setup lint test pytest demo bench

help:
	@echo 'make demo    set up, then run the demo (see README.md)'
	@echo 'make test    set up, lint (ruff), then the tests (pytest tests/)'
	@echo 'make setup   create/update .venv: pinned wheels, gear_msgs, gear_sim, gear_analysis, AOT kernels'
	@echo 'make lint    set up, then ruff check $(LINT_PATHS)'
	@echo 'make bench   set up, then run every benchmarks/bench_*.py'

# setup ends with the stepper's kernels compiled ahead of time (docs/setup.md, "Ahead-of-time
# kernels": a warm start without importing Numba); with a current build a one-line no-op. Without
# a C compiler it fails with one line and the simulator keeps using the Numba JIT kernels.
setup:
	@GEAR_VENV="$(abspath $(VENV))" scripts/setup.sh
	@$(VENV)/bin/gear-sim build-kernels || echo 'setup: WARNING: no ahead-of-time kernels (see the line above); the simulator uses the Numba JIT kernels'

lint: setup
	$(RUFF) check $(LINT_PATHS)

# setup + lint + pytest, in that order (lint depends on setup).
test: lint
	$(PY) -m pytest tests $(PYTEST_ARGS)

demo: setup
	@GEAR_VENV="$(abspath $(VENV))" DEMO_DIR="$(abspath $(DEMO_DIR))" scripts/demo.sh

bench: setup
	@shopt -s nullglob; benches=(benchmarks/bench_*.py); \
	if [ $${#benches[@]} -eq 0 ]; then echo 'bench: no benchmarks/bench_*.py yet'; exit 0; fi; \
	status=0; \
	for bench in "$${benches[@]}"; do \
	    echo "=== $$bench"; \
	    $(PY) "$$bench" || { echo "bench: $$bench failed" >&2; status=1; }; \
	done; \
	exit $$status
