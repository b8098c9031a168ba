# Two commands do all set-up on a fresh machine:
#   make demo   set up, then run the main job on the built-in default scenario
#   make test   set up, then run the whole test suite (reduced form of slow reproductions)
#   (tiers: make test-unit, or PYTEST_ARGS='-m ros' / '-m integration'; CONTRIBUTING.md)
SHELL := /bin/bash
VENV ?= .venv
PY := $(VENV)/bin/python
ENV := source scripts/env.sh &&
PYTEST_ARGS ?=

.PHONY: setup demo test test-unit test-full lint typecheck bench clean

setup:
	@bash scripts/setup.sh

demo: setup
	@$(ENV) $(VENV)/bin/lsmetro demo --out demo_out

test: setup
	@$(ENV) $(PY) -m pytest -q -n 2 --durations=20 $(PYTEST_ARGS)

test-unit: setup
	@$(ENV) $(PY) -m pytest -q -n 2 --durations=20 -m 'not ros and not integration' $(PYTEST_ARGS)

test-full: setup
	@$(ENV) LSMETRO_FULL=1 $(PY) -m pytest -q -n 2 --durations=20 --runslow $(PYTEST_ARGS)

lint: setup
	@$(VENV)/bin/ruff check lsmetro_ros test

typecheck: setup
	@$(VENV)/bin/mypy

bench: setup
	@$(ENV) $(VENV)/bin/lsmetro bench sim --json

clean:
	rm -rf build install log demo_out .pytest_cache
