# hom: all set-up happens here. `make run` and `make test` create and use .venv.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
SHARED ?= $(abspath ../shared)
export HOM_HAND_PATH ?= $(SHARED)/hands:$(SHARED)/hands_upstream
HAND ?= all
OUT ?= results
JOBS ?= auto

.PHONY: run test test-slow lint bench clean browser

$(STAMP): pyproject.toml
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "error: $(PYTHON) not found; install Python 3.11 or run make PYTHON=/path/to/python3.11"; exit 2; }
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[dev]'
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/hom run screwdriver --hand $(HAND) --out $(OUT) --jobs $(JOBS)

# Headless Chromium for the teleop page test (Debian's package); best effort: without apt
# (or root) the test skips with a reason and `make test` goes on.
browser:
	@command -v chromium >/dev/null 2>&1 || { command -v apt-get >/dev/null 2>&1 && \
	  { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium; } \
	  >/dev/null 2>&1; } || echo "note: chromium not installed; the browser test will skip"

# The tests run with the allocator the hom command uses (mimalloc, hom.allocator).
test: $(STAMP) browser
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/python -m hom.allocator $(BIN)/pytest -q

test-slow: $(STAMP)
	$(BIN)/python -m hom.allocator $(BIN)/pytest -q -m slow

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_planner.py

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks

clean:
	rm -rf $(VENV) results
