# jaxcam: common tasks. `make setup` once, then `make test`.
PYTHON ?= .venv/bin/python

.PHONY: setup test lint bench bench-gpu clean

setup:
	python3 -m venv .venv
	$(PYTHON) -m pip install --upgrade pip
	$(PYTHON) -m pip install -e ".[test,viz]"

test:
	$(PYTHON) -m pytest

lint:
	$(PYTHON) -m ruff check jaxcam tests benchmarks experiments

bench:
	$(PYTHON) -m benchmarks.core

clean:
	rm -rf build dist *.egg-info .pytest_cache
