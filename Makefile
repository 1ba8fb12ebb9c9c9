# The two commands of the README:  `make train ARGS="algo=ergn_lstm env.uavs=10"`  and  `make test`.
# Each one creates .venv on first use. GPU users pick their torch build, e.g.
#   make train TORCH_SPEC="torch==2.13.0" TORCH_INDEX="--index-url https://download.pytorch.org/whl/cu128"
PYTHON ?= python3
VENV ?= .venv
TORCH_SPEC ?= torch==2.13.0
TORCH_INDEX ?=
ARGS ?=
PY := $(VENV)/bin/python

.PHONY: setup train evaluate report test lint bench

$(VENV)/.installed: pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q $(TORCH_INDEX) "$(TORCH_SPEC)"
	$(PY) -m pip install -q -e ".[dev,all]"
	touch $@

setup: $(VENV)/.installed

train: $(VENV)/.installed
	$(PY) -m ergn_rl.train $(ARGS)

evaluate: $(VENV)/.installed
	$(PY) -m ergn_rl.evaluate $(ARGS)

report: $(VENV)/.installed
	$(PY) -m ergn_rl.report $(ARGS)

test: $(VENV)/.installed
	$(PY) -m ruff check .
	$(PY) -m pytest -q -n 2 --dist loadgroup $(ARGS)

lint: $(VENV)/.installed
	$(PY) -m ruff check .

bench: $(VENV)/.installed
	$(PY) benchmarks/env_throughput.py
	$(PY) benchmarks/modules.py
	$(PY) benchmarks/train_throughput.py
