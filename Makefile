# Two commands do all set-up on a fresh machine:
#   make demo   set up, then run the main job on the built-in default scenario
#   make test   set up, then run the whole test suite (reduced form of slow reproductions)
SHELL := /bin/bash
VENV ?= .venv
PY := $(VENV)/bin/python
ENV := source scripts/env.sh &&
PYTEST_ARGS ?=

.PHONY: setup demo test test-full lint bench clean

setup:
	@bash scripts/setup.sh

demo: setup
	@$(ENV) $(VENV)/bin/lsmetro demo --out demo_out

test: setup
	@$(ENV) $(PY) -m pytest -q -n 2 $(PYTEST_ARGS)

test-full: setup
	@$(ENV) LSMETRO_FULL=1 $(PY) -m pytest -q -n 2 --runslow $(PYTEST_ARGS)

lint: setup
	@$(VENV)/bin/ruff check lsmetro_ros test

bench: setup
	@$(ENV) $(VENV)/bin/lsmetro bench sim --json

clean:
	rm -rf build install log demo_out .pytest_cache
