# Set-up and entry points. `make study` rebuilds the whole study; `make test` runs the tests.
VENV ?= .venv
PY := $(VENV)/bin/python
export PATH := $(abspath $(VENV))/bin:$(PATH)

# The tracking store the stages write by default (stackguide.pipeline.tracking: ./mlflow.db and
# ./mlartifacts/ in the folder they run in). The server binds 127.0.0.1 only; MLFLOW_HOST=0.0.0.0
# opens it to the network (then put it behind authentication). Its own variable: a HOST set in
# the environment for something else must not open the server.
MLFLOW_HOST ?= 127.0.0.1
PORT ?= 5000
# the server needs mlflow, not the project: install only when no mlflow is on the PATH
MLFLOW_NEEDS := $(if $(shell PATH="$(PATH)" command -v mlflow 2>/dev/null),,install)
MLFLOW_DB ?= $(CURDIR)/mlflow.db
MLFLOW_ARTIFACTS ?= $(CURDIR)/mlartifacts

.PHONY: install study quick test test-fast lint bench mlflow-server mlflow-ui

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

# Two workers (this machine's two cores), a module whole on one worker (its module fixtures
# built once), the longest modules first (tests/conftest.py orders them). A worker that dies is
# not replaced: its test is named as the one it crashed on, the other worker finishes, and the
# run fails, instead of rerunning the crashing test on each replacement.
XDIST := -n 2 --dist loadfile --no-loadscope-reorder --max-worker-restart=0

test: install  ## the test suite (slow end-to-end tests included)
	$(PY) -m pytest $(XDIST)

test-fast: install  ## the edit loop: every test not marked slow (no stage run to completion, no pipeline, no server)
	$(PY) -m pytest $(XDIST) -m "not slow" -q

lint: install
	$(PY) -m ruff check .

bench: install  ## the benchmark scripts, each prints ratios against its baseline
	for b in benchmarks/bench_*.py; do echo "== $$b"; $(PY) $$b || exit 1; done

mlflow-server: $(MLFLOW_NEEDS)  ## tracking server for parallel or remote writers: MLFLOW_TRACKING_URI=http://127.0.0.1:$(PORT)
	mlflow server --host $(MLFLOW_HOST) --port $(PORT) --workers 2 \
	  --backend-store-uri sqlite:///$(abspath $(MLFLOW_DB)) \
	  --artifacts-destination $(abspath $(MLFLOW_ARTIFACTS))

mlflow-ui: $(MLFLOW_NEEDS)  ## browse the local store read-mostly (one worker), same binding and port
	mlflow ui --host $(MLFLOW_HOST) --port $(PORT) \
	  --backend-store-uri sqlite:///$(abspath $(MLFLOW_DB)) \
	  --artifacts-destination $(abspath $(MLFLOW_ARTIFACTS))
