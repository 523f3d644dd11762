# `make demo` and `make test` set the environment up themselves (scripts/setup.sh).
SHELL := /bin/bash
PYTEST_ARGS ?=

# CI sizes for the slow end-to-end tests (smaller than the acceptance sweeps; raise them locally).
export DEXGYS_OBJECT_SEEDS ?= 8

.PHONY: setup demo gallery lint test test-fast bench clean

setup:
	@./scripts/setup.sh

DEMO_TEXT ?= To use a mug, wrap around the handle with your forefinger, middle finger and thumb.

demo: setup
	@source scripts/env.sh && .venv/bin/dexgys generate --object mug --text "$(DEMO_TEXT)" -n 8 --seed 0 \
		--settle --relax --out out/demo/grasps.json --render out/demo/grasps.png

gallery: setup
	@source scripts/env.sh && .venv/bin/dexgys hands gallery --out out/gallery

# ruff (lint and format) and mypy, configured in pyproject.toml; part of `make test` and so of CI.
LINT = .venv/bin/ruff check src tests benchmarks && .venv/bin/ruff format --check -q src tests benchmarks \
	&& .venv/bin/mypy

lint: setup
	@$(LINT)

test:
	@DEXGYS_SETUP_BROWSER=1 ./scripts/setup.sh
	@$(LINT)
	@source scripts/env.sh && DEXGYS_RUN_SLOW=1 .venv/bin/python -m pytest $(PYTEST_ARGS)

test-fast: setup
	@source scripts/env.sh && .venv/bin/python -m pytest $(PYTEST_ARGS)

bench: setup
	@source scripts/env.sh && for b in benchmarks/bench_*.py; do echo "== $$b"; .venv/bin/python $$b; done

clean:
	rm -rf out .pytest_cache
