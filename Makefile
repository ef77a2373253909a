# The README's two commands: `make demo` and `make test`. Each creates .venv if missing.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-oldest lint bench bench-accuracy sweep docs clean

$(BIN)/python:
	$(PY) -m venv $(VENV)

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e ".[all,dev,docs]"
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/tpdmp bench obstacle --out results/obstacle --json results/obstacle/results.json
	$(BIN)/tpdmp bench sweeping --out results/sweeping --json results/sweeping/results.json --render
	$(BIN)/tpdmp bench striking --out results/striking --json results/striking/results.json --render

test: $(STAMP)
	$(BIN)/python -m pytest

# The suite on the oldest versions pyproject.toml allows (its '>=' floors pinned by
# .ci/oldest_constraints.py) for the core and every extra the tests import, in its own venv.
OLDEST := .venv-oldest
OLDEST_STAMP := $(OLDEST)/.installed

$(OLDEST)/bin/python:
	$(PY) -m venv $(OLDEST)

$(OLDEST_STAMP): $(OLDEST)/bin/python pyproject.toml .ci/oldest_constraints.py
	$(OLDEST)/bin/python .ci/oldest_constraints.py > $(OLDEST)/oldest.txt
	$(OLDEST)/bin/python -m pip install -q -r $(OLDEST)/oldest.txt -e .
	touch $(OLDEST_STAMP)

test-oldest: $(OLDEST_STAMP)
	$(OLDEST)/bin/python -m pip list --format=freeze | grep -iE "^($$(cut -d= -f1 $(OLDEST)/oldest.txt | paste -sd'|'))=="
	$(OLDEST)/bin/python -m pytest -p no:cacheprovider

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/mypy

# The documentation site (API reference, method page, gallery); warnings are errors.
docs: $(STAMP)
	$(BIN)/sphinx-build -W --keep-going -q -b html docs docs/_build/html

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_speed.py

bench-accuracy: $(STAMP)
	nice -n 10 $(BIN)/python benchmarks/generalization.py --jobs 2

sweep: $(STAMP)
	$(BIN)/python benchmarks/sensitivity.py

clean:
	rm -rf $(VENV) $(OLDEST) results docs/_build docs/generated docs/auto_examples .pytest_cache .mypy_cache .ruff_cache
