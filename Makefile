# oceanwarp: every target bootstraps its own virtual environment.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
PYTEST_ARGS ?=

.PHONY: venv blender-venv test test-generic test-all render bench golden lint clean

venv: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

## Blender as a Python module, for the USD import test (large: ~0.5 GB download).
blender-venv:
	bash tools/setup_blender_venv.sh

## Run the test suite (the regression of configs/ci/ against golden/ included).
## The Blender import test runs when .venv-blender exists (make blender-venv; CI does).
test: venv
	$(BIN)/python -m pytest -q -m "not slow" $(PYTEST_ARGS)

## The regression suite again on Warp's generic CPU target (OCEANWARP_CPU_FLAGS=""),
## with its own kernel cache, against the same goldens: another machine's build.
test-generic: venv
	OCEANWARP_CPU_FLAGS="" OCEANWARP_KERNEL_CACHE="$${OCEANWARP_KERNEL_CACHE:-.cache/warp}-generic" \
	  $(BIN)/python -m pytest -q tests/test_regression_suite.py $(PYTEST_ARGS)

## Everything, slow tests included.
test-all: venv
	$(BIN)/python -m pytest -q $(PYTEST_ARGS)

## Render configs/default.yaml into out/default/.
render: venv
	$(BIN)/oceanwarp render configs/default.yaml -o out/default

## Benchmarks: ratios against peers measured in the same run; writes bench/results.json.
## The Blender peers (Ocean modifier, Cycles) need .venv-blender: built here when this
## machine has Python 3.11 (as CI does); without it they are skipped with a line saying so.
bench: venv
	-@if python3 -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))'; then \
	  bash tools/setup_blender_venv.sh; fi
	$(BIN)/python bench/run.py --json bench/results.json $(BENCH_ARGS)

## Re-bless every regression golden deliberately (refuses to run in CI).
golden: venv
	$(BIN)/oceanwarp regress -q || [ $$? -ne 2 ]
	$(BIN)/oceanwarp bless --all-cases --all -m "$${MSG:-make golden}"

lint: venv
	$(BIN)/ruff check oceanwarp tests bench

clean:
	rm -rf $(VENV) .venv-blender out build *.egg-info .pytest_cache .ruff_cache .cache
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
