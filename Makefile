# The two commands of the README's quick start, each setting up .venv on first use.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: reproduce test lint bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet -e '.[dev]'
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

clean:
	rm -rf $(VENV) results runs
