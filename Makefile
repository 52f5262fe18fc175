# Two commands do all the set-up on a fresh machine: `make run` and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -e '.[dev,ray]'
	touch $(STAMP)

.PHONY: install run test test-fast lint bench fuzz
install: $(STAMP)

run: $(STAMP)
	$(BIN)/epgsim run scenarios/us101_onramp.yaml

lint: $(STAMP)
	$(BIN)/ruff check epgsim planners tests
	$(BIN)/ruff check --select F experiments

test: lint
	$(BIN)/python -m pytest tests

test-fast: lint
	$(BIN)/python -m pytest tests -m "not slow"

bench: $(STAMP)
	$(BIN)/epgsim bench sim

# The input fuzzing suite (tests/test_fuzz.py, hypothesis profile "fuzz") in rounds with fresh
# seeds for FUZZ_MINUTES minutes (default 10); `make test` runs it with a small budget.
fuzz: $(STAMP)
	FUZZ_MINUTES=$${FUZZ_MINUTES:-10} $(BIN)/python tests/fuzz_support.py
