# vergecal: `make run` starts the dashboard on the simulated rig, `make test` runs every check.
# Both set up what they need first: Debian packages (scripts/system-deps.sh), then .venv.

PYTHON ?= python3.11
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: run test setup lock lint typecheck pytest firmware firmware-test bench clean help

help:
	@echo "make run    start the dashboard on the simulated rig (http://127.0.0.1:8000)"
	@echo "make test   set up, then lint, type-check, build and test the firmware, run pytest"
	@echo "make bench  run the benchmarks under bench/"

setup: $(STAMP)

$(STAMP): pyproject.toml constraints.txt scripts/system-deps.sh
	bash scripts/system-deps.sh
	@$(PYTHON) -c 'import sys; assert sys.version_info[:2] == (3, 11)' 2>/dev/null \
	  || { echo "needs Python 3.11 as $(PYTHON) (or: make PYTHON=/path/to/python3.11)" >&2; exit 1; }
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q -c constraints.txt -e '.[dev]'
	touch $@

lock:
	rm -rf .venv-lock && $(PYTHON) -m venv .venv-lock
	.venv-lock/bin/pip install -q -e '.[dev]'
	{ echo "# Every Python package of .venv, pinned (written by make lock; direct pins: pyproject.toml)"; \
	  .venv-lock/bin/pip freeze --exclude-editable | grep -v '^vergecal'; } > constraints.txt
	rm -rf .venv-lock

run: setup
	$(BIN)/vergecal serve

lint: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

typecheck: setup
	$(BIN)/mypy

firmware: setup
	$(MAKE) -C hw/firmware

firmware-test: setup
	$(MAKE) -C hw/firmware test

pytest: setup
	$(BIN)/pytest -q

test: lint typecheck firmware-test pytest

bench: setup
	@for b in bench/*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache
	$(MAKE) -C hw/firmware clean
