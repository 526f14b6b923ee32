# jaxcam: common tasks. `make setup` once, then `make test`.
PYTHON ?= .venv/bin/python

.PHONY: setup test test-all lint bench paper clean

setup:
	python3 -m venv .venv
	$(PYTHON) -m pip install --upgrade pip
	$(PYTHON) -m pip install -e ".[test,viz]"

# Two or more workers (one per core, at most 4), each test file on one worker so that module
# fixtures (a trained run, a 4-device subprocess) are built once, dealt in the order tests/conftest.py
# gives them (the costliest first; xdist would otherwise deal the files with the most tests first,
# which left the 4-device subprocess to the end); compilation is single-threaded,
# so on CI's 2 cores this takes about half the time of a plain `pytest`. `make test` (CI's) runs every
# test but those marked slow: the longer trainings and the redundant cases of the costliest
# equivalence checks, which `make test-all` adds (docs/design/performance.md, "The test suite").
test:
	$(PYTHON) -m pytest -n auto --maxprocesses 4 --dist loadfile --no-loadscope-reorder -m "not slow"

test-all:
	$(PYTHON) -m pytest -n auto --maxprocesses 4 --dist loadfile --no-loadscope-reorder

lint:
	$(PYTHON) -m ruff check jaxcam tests benchmarks experiments

bench:
	$(PYTHON) -m benchmarks.core

# Every table and figure rebuilt from the committed run files (RESULTS.md; --list shows the steps).
paper:
	$(PYTHON) -m experiments.paper

clean:
	rm -rf build dist *.egg-info .pytest_cache
