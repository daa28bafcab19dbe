# The two commands of the README's quick start, each setting up .venv on first use.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: reproduce test lint bench mutation clean

# --no-compile: pip would otherwise byte-compile every module it installs, most of which no run
# imports; Python compiles the modules a run imports as it imports them (docs/performance.md).
$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --no-compile -e '.[dev]'
	touch $(STAMP)

## make reproduce: the paper's three cases, report in results/reproduction/report.md
reproduce: $(STAMP)
	$(BIN)/vlctrl reproduce --out results/reproduction --force

## make test: lint, type check and the test suite on both cores
test: $(STAMP) lint
	$(BIN)/python -m pytest -n 2 -q

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

bench: $(STAMP)
	$(BIN)/python bench/perf.py

## make mutation: the mutation check of the core (docs/mutation.md, which gives its run time);
## never part of `make test`. MUTATION_EVERY=K runs every K-th mutmut mutant (1: all),
## KERNEL_EVERY=K every K-th cosmic-ray mutant of the numba kernels (each costs a compile).
MUTATION_EVERY ?= 4
KERNEL_EVERY ?= 8
mutation: $(STAMP)
	$(BIN)/python -m pip install --quiet --no-compile -e '.[dev,mutation]'
	rm -rf mutants
	$(BIN)/python tools/mutation_sample.py $(MUTATION_EVERY) > mutants.txt
	NUMBA_CACHE_DIR=$(CURDIR)/mutants/.numba-cache nice -n 10 $(BIN)/mutmut run --max-children 2 $$(cat mutants.txt)
	$(BIN)/mutmut results
	nice -n 10 $(BIN)/python tools/mutation_cr.py --every $(KERNEL_EVERY) kernels
	nice -n 10 $(BIN)/python tools/mutation_cr.py trajectories

clean:
	rm -rf $(VENV) results runs mutants mutants.txt
