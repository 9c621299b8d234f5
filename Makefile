# pdgn-jax: every target works from a fresh clone; `make install` creates .venv.
PYTHON_GIVEN := $(filter command line environment environment override,$(origin PYTHON))
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
# PY is the venv's own interpreter, not a setting: given on the command line it would make the
# venv look like another Python's, and the install recipe would remove it.
ifeq ($(origin PY),command line)
$(error PY=$(PY) cannot be set: it is $$(VENV)/bin/python; give PYTHON= (the Python that builds the venv) or VENV=)
endif
PIP    := $(PY) -m pip
PDGN   := $(VENV)/bin/pdgn

ENV    ?= spread
ALGO   ?= pdgn
SEEDS  ?= 5
PRESET ?= paper
SET    ?=
OUT    ?=

RUN    ?=
ARGS   ?=

.PHONY: install test test-slow lint train experiment ladder report render bench-env bench-train \
	bench-step-schedule bench-engagement-paper install-peers install-torch install-cuda \
	install-original install-hybrid constraints clean FORCE

# The venv is (re)built when it is missing, when the project's requirements change, and when it
# runs another Python (major.minor) than the one wanted: PYTHON's when given (`make install
# PYTHON=python3.12` over a 3.11 .venv rebuilds it), else its own, so a plain `make test` never
# swaps a venv's interpreter. Nothing changed: `make install` does nothing.
pyver = $(shell $(1) -c 'import sys; print("%d.%d" % sys.version_info[:2])' 2>/dev/null)
VENV_PYVER := $(if $(wildcard $(PY)),$(call pyver,$(PY)))
WANT_PYVER := $(if $(PYTHON_GIVEN),$(call pyver,$(PYTHON)),$(or $(VENV_PYVER),$(call pyver,$(PYTHON))))
STAMP := $(VENV)/.installed
ifneq ($(VENV_PYVER),$(WANT_PYVER))
$(STAMP): FORCE
endif
$(STAMP): pyproject.toml constraints.txt
	@test -n "$(WANT_PYVER)" || { echo "make: PYTHON=$(PYTHON) does not run a Python" >&2; exit 1; }
	@if test -d $(VENV) && test "$(VENV_PYVER)" != "$(WANT_PYVER)"; then \
		echo "rebuilding $(VENV): it runs Python $(or $(VENV_PYVER),?), PYTHON=$(PYTHON) is $(WANT_PYVER)"; \
		rm -rf $(VENV); fi
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(PIP) install -c constraints.txt -e '.[dev]'
	touch $(STAMP)

install: $(STAMP)

# The default suite on TEST_WORKERS pytest-xdist workers (0: in this process, one test at a time).
# The workers (and the subprocesses tests start) share one JAX compilation cache, new for each
# run and removed after it: a program compiled by one is loaded by the others (a clean clone
# on an idle 2-core machine, 2026-12-25: 466 s against 556 s without); nothing outlives the run.
# The default suite compiles with XLA:CPU's backend at optimisation level 1 (TEST_XLA_FLAGS;
# TEST_XLA_FLAGS= gives XLA's default): compiling is most of the suite's time, and the tests
# check our programs, not LLVM's optimiser. A clean clone on this 2-core machine, 2026-12-25:
# 490 s at level 1 against 534-604 s at the default (all 673 pass at both). Level 0 was faster
# (433 s) but not the same program: the lock-step chunk's ε differed from the per-episode
# chunk's by an ulp (a bitwise test across the two programs), and the unicycle flock's one
# start ended 7.5 m from its rally point (a chaotic rollout: that test now reads 16 starts).
# Tests against recorded numbers keep their tolerances; bitwise tests compare two runs under the
# same flags (their subprocesses that set XLA_FLAGS run at the default level). `make test-slow`
# and every other target: the default.
TEST_WORKERS ?= 2
TEST_XLA_FLAGS ?= --xla_backend_optimization_level=1
with_jax_cache = cache=$$(mktemp -d) && JAX_COMPILATION_CACHE_DIR=$$cache $(1); \
	status=$$?; rm -rf "$$cache"; exit $$status
test: install
	$(call with_jax_cache,XLA_FLAGS="$$XLA_FLAGS $(TEST_XLA_FLAGS)" $(PY) -m pytest -q -n $(TEST_WORKERS))

# Long end-to-end checks (learning on spread quick, …), excluded from `make test`.
test-slow: install
	$(call with_jax_cache,$(PY) -m pytest -q -m slow)

# P-DGN on ENV with the paper's table config, SEEDS seeds vmapped in one program.
train: install
	$(PDGN) train --env $(ENV) --algo $(ALGO) --seeds $(SEEDS) --preset $(PRESET) \
		$(if $(SET),--set $(SET)) $(if $(OUT),--out $(OUT))

# Every algorithm of ENV's paper table into runs/ENV-PRESET (or OUT), then the report.
experiment: install
	$(PDGN) experiment --env $(ENV) --seeds $(SEEDS) --preset $(PRESET) \
		$(if $(SET),--set $(SET)) $(if $(OUT),--out $(OUT))

# A ladder (experiments/<LADDER>_ladder.py) into runs/<LADDER>-ladder (or OUT), then its report:
# spread's learnability ladder (every learner and two references on every rung, g per learner
# and rung) or Platform's and Goal's learner ladders (one ingredient per rung, from Bester's
# P-DQN to ours).
# make ladder SEEDS=3 [SET="env.landmark_order=nearest" OUT=runs/spread-ladder-nearest]
# make ladder LADDER=platform SEEDS=5   (or LADDER=goal)
LADDER ?= spread
ladder: install
	$(PDGN) ladder --env $(LADDER) --seeds $(SEEDS) $(if $(SET),--set $(SET)) $(if $(OUT),--out $(OUT))

report: install
	$(PDGN) report $(or $(OUT),runs/$(ENV)-$(PRESET))

# make render RUN=runs/spread-quick/pdgn ARGS="--seed 2 --out pdgn.gif"
render: install
	$(PDGN) render $(RUN) $(ARGS)

# Freeze the current .venv into constraints.txt (jax pinned per Python version by hand).
constraints: install
	$(PIP) freeze --exclude-editable | grep -vE '^(jax|jaxlib|torch)==' > constraints.new
	@echo "review constraints.new, then replace constraints.txt (keep the jax/jaxlib lines)"

lint: install
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

# Env throughput: spread (with JaxMARL's ratio when `make install-peers` has run, and mpe2's),
# then engagement; both reports in docs/benchmarks.
PEERS_VENV  ?= .venv-peers
PEERS_PY    := $(PEERS_VENV)/bin/python
PEERS_STAMP := $(PEERS_VENV)/.installed
BENCH_ENV_ARGS ?= --out docs/benchmarks/bench_env.md

bench-env: install
	$(PY) benchmarks/bench_env.py --peers-python $(PEERS_PY) $(BENCH_ENV_ARGS)
	$(PY) benchmarks/bench_engagement.py --out docs/benchmarks/bench_engagement.md

# JaxMARL for bench-env, in its own venv (its pins are its own); never needed by `make test`.
$(PEERS_STAMP): benchmarks/peers/requirements.txt
	test -x $(PEERS_PY) || $(PYTHON) -m venv $(PEERS_VENV)
	$(PEERS_PY) -m pip install -q --upgrade pip
	$(PEERS_PY) -m pip install -r benchmarks/peers/requirements.txt
	touch $(PEERS_STAMP)

install-peers: $(PEERS_STAMP)

# Trainer throughput, GFLOP/s vs a matmul roofline, PyTorch and seeds ratios (docs/benchmarks).
bench-train: install
	$(PY) benchmarks/bench_train.py --out docs/benchmarks/bench_train.md
	$(PY) benchmarks/bench_step_schedule.py --out docs/benchmarks/bench_train.md

# bench-train's section 7 alone: the "step" schedule's seeds (Platform, Goal) against the original
# PyTorch code (skipped with a line without its venv and checkouts; ~20-30 min on 2 cores)
bench-step-schedule: install
	$(PY) benchmarks/bench_step_schedule.py --out docs/benchmarks/bench_train.md

# Engagement at paper scale (Table 2, 60 UAVs): s per episode, compile, FLOPs, memory, and
# Table 3's 5 × 18 000 episodes projected from them (10-20 min; docs/benchmarks).
bench-engagement-paper: install
	$(PY) benchmarks/engagement_paper.py --out docs/benchmarks/engagement_paper.md

# PyTorch (CPU wheel) for bench-train's side-by-side; kept out of install and test.
install-torch: install
	$(PIP) install torch==2.13.0

# cycraig/MP-DQN's original PyTorch agents on cycraig/gym-platform and gym-goal, for
# benchmarks/pamdp_original.py and benchmarks/record_pamdp_fixtures.py (docs/pamdp-original.md),
# in a venv of their own: gym 0.26 (the oldest that installs here), numpy < 2 (gym 0.26 breaks on
# 2), torch CPU. Never part of install or test; the checkouts are given to the scripts by path.
ORIG_VENV  ?= .venv-orig
ORIG_PY    := $(ORIG_VENV)/bin/python
ORIG_STAMP := $(ORIG_VENV)/.installed
$(ORIG_STAMP): benchmarks/pamdp_original_requirements.txt
	test -x $(ORIG_PY) || $(PYTHON) -m venv $(ORIG_VENV)
	$(ORIG_PY) -m pip install -q --upgrade pip
	$(ORIG_PY) -m pip install -r benchmarks/pamdp_original_requirements.txt
	touch $(ORIG_STAMP)

install-original: $(ORIG_STAMP)

# Their agent on our env (benchmarks/pamdp_our_env.py, `pamdp_original.py train --our-env`): the
# project (jax, NumPy 2) and what their code needs (torch CPU, gym 0.26.2) in one venv of its own.
HYBRID_VENV  ?= .venv-hybrid
HYBRID_PY    := $(HYBRID_VENV)/bin/python
HYBRID_STAMP := $(HYBRID_VENV)/.installed
$(HYBRID_STAMP): benchmarks/pamdp_hybrid_requirements.txt pyproject.toml constraints.txt
	test -x $(HYBRID_PY) || $(PYTHON) -m venv $(HYBRID_VENV)
	$(HYBRID_PY) -m pip install -q --upgrade pip
	$(HYBRID_PY) -m pip install -c constraints.txt -e . -r benchmarks/pamdp_hybrid_requirements.txt
	touch $(HYBRID_STAMP)

install-hybrid: $(HYBRID_STAMP)

# The CUDA build of the pinned jax, for an NVIDIA GPU (docs/gpu.md); kept out of install and test.
# jax[cuda12] under constraints.txt is jax[cuda12]==the pinned version: the extra pins its
# jax-cuda12-plugin to that version and brings NVIDIA's CUDA wheels (a few GB). CUDA=13 takes
# the CUDA 13 build, which needs a driver whose `nvidia-smi` shows CUDA Version >= 13.0; Python
# 3.12's jax 0.12.1 has no CUDA 12 PJRT wheel on PyPI (jax-cuda12-pjrt stops at 0.12.0.1,
# checked 2026-12-15), so there use CUDA=13. The last line shows whether JAX sees the GPU.
CUDA ?= 12
install-cuda: install
	$(PIP) install -c constraints.txt 'jax[cuda$(CUDA)]'
	$(PY) -c 'import jax; print("jax", jax.__version__, "backend:", jax.default_backend(), jax.devices())'

clean:
	rm -rf $(VENV) .pytest_cache build *.egg-info
