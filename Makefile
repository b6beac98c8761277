# The two commands: `make run` (the main job) and `make test` (the suite).
# Both build the environment first when it is missing or older than pyproject.toml.

SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
export DEBIAN_FRONTEND := noninteractive

.PHONY: run test test-slow bench bench-fidelity lint env system-deps browser-deps clean

env: $(STAMP)

# System packages: graphviz for every picture, chromium for the report's browser test.
system-deps:
	@command -v dot >/dev/null 2>&1 || { echo "installing graphviz (dot)"; \
	  (apt-get update -qq || true) && apt-get install -y -qq graphviz >/dev/null; }

browser-deps:
	@command -v chromium >/dev/null 2>&1 || { echo "installing chromium"; \
	  (apt-get update -qq || true) && apt-get install -y -qq chromium >/dev/null; }

$(STAMP): pyproject.toml
	@$(MAKE) --no-print-directory system-deps
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev]'
	@# bytecode ahead of time: with PYTHONDONTWRITEBYTECODE set, every command would compile
	@# the project again (0.1 s of a 0.3 s `pfsm cost`)
	@$(PY) -m compileall -q pfsm calibrate verify synth reports >/dev/null || true
	@touch $(STAMP)

run: $(STAMP)
	$(VENV)/bin/pfsm run

test: $(STAMP) browser-deps
	$(PY) -m pytest -q -ra -p no:cacheprovider

test-slow: $(STAMP) browser-deps
	$(PY) -m pytest -q -ra -p no:cacheprovider -m slow

bench: $(STAMP)
	$(PY) -m pytest -q -s -p no:cacheprovider -m bench bench

bench-fidelity: $(STAMP)
	$(PY) -m pytest -q -s -p no:cacheprovider -m bench bench/bench_fidelity.py

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/lint-imports --no-cache

clean:
	rm -rf $(VENV) out .pytest_cache .ruff_cache .import_linter_cache
