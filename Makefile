# Set-up and entry points. `make study` rebuilds the whole study; `make test` runs the tests.
VENV ?= .venv
PY := $(VENV)/bin/python
export PATH := $(abspath $(VENV))/bin:$(PATH)

.PHONY: install study quick test lint bench

install: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml requirements.lock
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -c requirements.lock -e '.[dev]'
	touch $@

study: install  ## the whole study at the paper's scale: dvc repro on local defaults
	dvc repro

quick: install  ## the same pipeline at toy scale, outputs under quick/ (the full study's untouched)
	dvc repro quick/dvc.yaml

test: install  ## the test suite (slow end-to-end tests included)
	$(PY) -m pytest

lint: install
	$(PY) -m ruff check .

bench: install  ## the benchmark scripts, each prints ratios against its baseline
	for b in benchmarks/bench_*.py; do echo "== $$b"; $(PY) $$b || exit 1; done
