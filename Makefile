# pdgn-jax: every target works from a fresh clone; `make install` creates .venv.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
PIP    := $(PY) -m pip
PDGN   := $(VENV)/bin/pdgn

ENV    ?= spread
ALGO   ?= pdgn
SEEDS  ?= 5
PRESET ?= paper
SET    ?=
OUT    ?=

.PHONY: install test test-slow lint train bench-env bench-train install-peers install-torch clean

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PIP) install --upgrade pip

install: $(PY)
	$(PIP) install -c constraints.txt -e '.[dev]'

test: install
	$(PY) -m pytest -q

test-slow: install
	$(PY) -m pytest -q -m slow

lint: install
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

bench-env: install
	$(PY) benchmarks/bench_env.py

clean:
	rm -rf $(VENV) .pytest_cache build *.egg-info
