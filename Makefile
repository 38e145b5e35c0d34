# rpr_arm: every target creates and fills .venv itself, idempotently, from pinned requirements.
PYTHON ?= python3.11
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.rpr-installed
BENCH_STAMP := $(VENV)/.rpr-bench-installed
MUTATE_STAMP := $(VENV)/.rpr-mutate-installed
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export RMW_IMPLEMENTATION ?= rmw_fastrtps_cpp
export MPLBACKEND ?= Agg
PYTEST_ARGS ?=

.PHONY: venv bytecode demo test test-unit fuzz bench mutate lint figures sweeps docs replay-all clean help

help:
	@echo "make venv    create/refresh .venv from requirements.txt + constraints.txt"
	@echo "make bytecode  compile rpr_arm's modules (every run target does it first: a node then starts on less CPU)"
	@echo "make demo    run config/scenarios/demo.yaml on the node graph (bag + figures in runs/demo)"
	@echo "make test    run every test tier (unit, nodes, scenarios) and the example law's tests ($(EXAMPLE))"
	@echo "make fuzz    the long Hypothesis profile of test/fuzz (readers, laws, config files, parameter services;"
	@echo "             about 10 min), then inputs and failures per target; make test runs its short profile"
	@echo "make bench   run the benchmarks in bench/ (installs bench/requirements.txt)"
	@echo "make mutate  mutation testing of the laws, the world and the codec (installs test/mutation/requirements.txt;"
	@echo "             MUTATE='rpr_controllers.joint_pd_gravity.*' for one module; hours for all, see docs/testing.md)"
	@echo "make sweeps  run every study of config/sweeps (rpr-sweep, SWEEP_WORKERS=2 local Dask workers; about 6 min"
	@echo "             on 2 busy cores), check the force study at every grid point, copy the figures and tables to docs"
	@echo "make lint    ruff check"
	@echo "make docs    regenerate docs/controllers/*.md from the laws (python -m rpr_sim.tools.controller_docs)"
	@echo "make replay-all  rpr-replay of every scenario's bag, in-process and on the graph, bit for bit (about 20 min on 2 shared cores)"

venv: $(STAMP)

# the example law plugin (docs/own_controller.md) is installed beside rpr_arm: make test runs its tests
EXAMPLE := examples/sliding_mode_law

$(STAMP): requirements.txt constraints.txt setup.py setup.cfg package.xml $(EXAMPLE)/pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements.txt -c constraints.txt
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e $(EXAMPLE)
	@touch $@

# rpr_arm's own bytecode, brought up to date: an editable install compiles none, and where
# PYTHONDONTWRITEBYTECODE is set (as on the CI machines) every node process compiled rpr_arm's modules
# again at each start, 80 ms of CPU each (docs/benchmarks.md, section 7)
bytecode: $(STAMP)
	@$(PY) -m compileall -q rpr_sim rpr_controllers rpr_interfaces rpr_arm bench $(EXAMPLE)/sliding_mode_law

demo: bytecode
	$(VENV)/bin/rpr-run config/scenarios/demo.yaml --out runs/demo

test: bytecode
	$(PY) -m pytest test $(EXAMPLE)/tests $(PYTEST_ARGS)

test-unit: $(STAMP)
	$(PY) -m pytest test/unit $(PYTEST_ARGS)

# test/fuzz with the long profile (random, thousands of inputs per pure target; test/fuzz/conftest.py);
# hypothesis is pinned in requirements.txt, so $(STAMP) installs it; pytest exits non-zero on a failed target
fuzz: $(STAMP)
	RPR_FUZZ_PROFILE=long $(PY) -m pytest test/fuzz -p no:cacheprovider $(PYTEST_ARGS)

figures: bytecode
	$(VENV)/bin/rpr-run --all --out runs

# every study of config/sweeps (or SWEEPS='pd_gains force_control'), from scratch, into runs/sweeps/<name>;
# the force study's closed form at every grid point; then docs/figures/sweep_<name>_*.png and docs/sweeps/<name>.csv
SWEEPS ?= $(basename $(notdir $(wildcard config/sweeps/*.yaml)))
SWEEP_WORKERS ?= 2

sweeps: bytecode
	@set -e; for s in $(SWEEPS); do \
	  $(VENV)/bin/rpr-sweep $$s --workers $(SWEEP_WORKERS) --out runs/sweeps/$$s --fresh; \
	  mkdir -p docs/sweeps; cp runs/sweeps/$$s/table.csv docs/sweeps/$$s.csv; \
	  for f in runs/sweeps/$$s/figures/*.png; do cp $$f docs/figures/sweep_$${s}_$$(basename $$f | cut -c4-); done; \
	done
	@if [ -f runs/sweeps/force_control/table.csv ]; then $(PY) test/scenarios/force_study.py runs/sweeps/force_control/table.csv; fi

$(BENCH_STAMP): $(STAMP) bench/requirements.txt
	$(PY) -m pip install --quiet --disable-pip-version-check -r bench/requirements.txt -c constraints.txt
	@touch $@

bench: $(BENCH_STAMP) bytecode
	$(PY) -m bench

# mutmut 3 (config: [tool.mutmut] in pyproject.toml) over test/mutation/scope.txt, or the globs in MUTATE;
# the fast unit tests that reach each mutated function, MUTATE_JOBS at a time; then the score per module
MUTATE_JOBS ?= 2
MUTATE ?= $(shell grep -v '^\#' test/mutation/scope.txt)

$(MUTATE_STAMP): $(STAMP) test/mutation/requirements.txt
	$(PY) -m pip install --quiet --disable-pip-version-check -r test/mutation/requirements.txt -c constraints.txt
	@touch $@

mutate: $(MUTATE_STAMP)
	$(VENV)/bin/mutmut run --max-children $(MUTATE_JOBS) $(foreach g,$(MUTATE),'$(g)')
	$(PY) test/mutation/report.py $(foreach g,$(MUTATE),'$(g)')

# every scenario of config/scenarios recorded, then replayed in-process and on the graph (make test: a few)
replay-all: bytecode
	RPR_REPLAY_ALL=1 $(PY) -m pytest test/scenarios/test_replayed_scenarios.py $(PYTEST_ARGS)

docs: $(STAMP)
	$(PY) -m rpr_sim.tools.controller_docs

lint: $(STAMP)
	$(VENV)/bin/ruff check .

clean:
	rm -rf $(VENV) build install log runs mutants .pytest_cache .ruff_cache
