# vergecal: `make run` starts the dashboard on the simulated rig, `make test` runs every check.
# Both set up what they need first: Debian packages (scripts/system-deps.sh), then .venv.

PYTHON ?= python3.11
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: run test setup lock lint typecheck pytest firmware firmware-test bench clean help \
        frontend frontend-test api-types screenshots

help:
	@echo "make run    start the dashboard on the simulated rig (http://127.0.0.1:8000)"
	@echo "make test   set up, then lint, type-check, build and test the firmware, run pytest"
	@echo "make bench  run the benchmarks under bench/"
	@echo "make frontend   build the dashboard (frontend/dist); make api-types  regenerate its API types"
	@echo "make screenshots  refresh docs/img/dashboard-*.png from the browser tests"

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

# The dashboard (frontend/): npm ci when the lock changed, vite build when a source changed.
NODE_STAMP := frontend/node_modules/.installed
FRONT_SRC  := $(shell find frontend/src -type f 2>/dev/null) frontend/index.html frontend/vite.config.ts \
              frontend/tsconfig.json frontend/scripts/copy-swagger.mjs

$(NODE_STAMP): frontend/package.json frontend/package-lock.json | $(STAMP)
	@node -e 'const [a, b] = process.versions.node.split(".").map(Number); process.exit(a > 20 || (a === 20 && b >= 19) ? 0 : 1)' \
	  || { echo "the dashboard needs Node.js 20.19 or newer (vite 8), found $$(node --version)" >&2; exit 1; }
	cd frontend && npm ci --no-audit --no-fund --loglevel=error
	touch $@

frontend/dist/index.html: $(NODE_STAMP) $(FRONT_SRC)
	cd frontend && npx vite build --logLevel warn && node scripts/copy-swagger.mjs

frontend: frontend/dist/index.html

frontend-test: $(NODE_STAMP)
	cd frontend && npx tsc --noEmit
	cd frontend && npx vitest run

api-types: $(NODE_STAMP)
	$(BIN)/python scripts/openapi.py

run: setup frontend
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

pytest: setup frontend
	$(BIN)/pytest -q

test: lint typecheck frontend-test firmware-test pytest

screenshots: setup frontend
	VERGECAL_SCREENSHOTS=docs/img $(BIN)/pytest -q tests/frontend/test_dashboard.py \
	  tests/frontend/test_view_*.py tests/frontend/test_story_browser.py

bench: setup
	@for b in bench/*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache frontend/node_modules frontend/dist
	$(MAKE) -C hw/firmware clean
