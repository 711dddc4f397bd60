# Two commands for a fresh machine: `make demo` and `make test`. Each does its own set-up.
SHELL := /bin/bash
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# Exact versions with hashes of everything `make install` puts in .venv (the sim, console and dev
# extras, pip and the build backend), and of the benchmark extra on top; `make lock` refreshes both.
LOCK := requirements/lock.txt
BENCH_LOCK := requirements/bench.txt
COMPILE = $(BIN)/uv pip compile --quiet --generate-hashes --python-version 3.11 --no-header
LATEST := .venv-latest
# The console page's three.js, from the npm registry at the versions web/package-lock.json pins
# (nothing third-party is in the repository; web/node_modules is git-ignored).
WEB_STAMP := web/node_modules/.installed

.PHONY: install chromium demo test lint typecheck unit bench bench-install lock check-latest clean

install: $(STAMP) $(WEB_STAMP) chromium

# The page's browser tests drive Debian's Chromium (Playwright never downloads one here).
chromium:
	@command -v chromium >/dev/null || { apt-get update -qq && apt-get install -y -qq chromium; }

$(WEB_STAMP): web/package-lock.json web/package.json
	@command -v npm >/dev/null || { apt-get update -qq && apt-get install -y -qq npm; }
	npm ci --prefix web --no-audit --no-fund
	touch $(WEB_STAMP)

# A new venv whenever the lock changes: what is installed is the lock, nothing left from before.
# The package itself is built without build isolation, by the locked setuptools.
$(STAMP): $(LOCK) pyproject.toml
	@command -v $(PY) >/dev/null || { echo "need $(PY) on PATH"; exit 1; }
	rm -rf $(VENV)
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --require-hashes -r $(LOCK)
	$(BIN)/pip install -q --no-deps --no-build-isolation -e .
	touch $(STAMP)

demo: install
	$(BIN)/python -m affordgrasp.demo --out demo-output

lint: install
	$(BIN)/ruff check src tests bench
	$(BIN)/ruff format --check src tests bench

typecheck: install
	$(BIN)/mypy

unit: install
	$(BIN)/pytest -q

test: lint typecheck unit

# Benchmarks are not tests: they print ratios measured in one run on this machine.
bench-install: install
	@dpkg -s libusb-1.0-0 >/dev/null 2>&1 || { apt-get update -qq && apt-get install -y -qq libusb-1.0-0; }
	$(BIN)/pip install -q --require-hashes -r $(LOCK) -r $(BENCH_LOCK)

bench: bench-install
	$(BIN)/python bench/bench_pipeline.py
	$(BIN)/python bench/bench_cell.py

# Refresh the locks to the newest versions the ranges in pyproject.toml allow (uv is in the lock).
# Resolved for this machine's kind: Python 3.11 on x86-64 Linux.
lock: install
	$(COMPILE) --upgrade pyproject.toml requirements/tools.in --extra sim --extra console \
		--extra dev -o $(LOCK)
	$(COMPILE) --upgrade pyproject.toml --extra bench -c $(LOCK) -o $(BENCH_LOCK)

# Drift, before users see it: the newest versions the ranges allow, in a scratch venv, and the
# whole test suite there but the check that .venv is the lock. Not part of `make test`.
check-latest: install
	rm -rf $(LATEST)
	$(PY) -m venv $(LATEST)
	$(COMPILE) --upgrade pyproject.toml requirements/tools.in --extra sim --extra console \
		--extra dev -o $(LATEST)/requirements.txt
	$(LATEST)/bin/pip install -q --require-hashes -r $(LATEST)/requirements.txt
	$(LATEST)/bin/pip install -q --no-deps --no-build-isolation -e .
	@echo "check-latest: versions that differ from $(LOCK):"
	@diff <(grep -E '^[A-Za-z0-9]' $(LOCK) | cut -d' ' -f1) \
		<(grep -E '^[A-Za-z0-9]' $(LATEST)/requirements.txt | cut -d' ' -f1) || true
	$(LATEST)/bin/ruff check src tests bench
	$(LATEST)/bin/mypy
	$(LATEST)/bin/pytest -q -p no:cacheprovider \
		--deselect tests/test_setup.py::test_every_installed_package_is_the_locked_version

clean:
	rm -rf $(VENV) $(LATEST) web/node_modules demo-output .pytest_cache .mypy_cache .ruff_cache
