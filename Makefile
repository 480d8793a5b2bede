# Two commands set everything up on a fresh machine: `make demo` and `make test`.
# Both create the virtual environment in .venv and install kinretarget into it when needed.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.kinretarget-installed

.PHONY: demo test lint bench clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/kinretarget demo

lint: $(STAMP)
	$(VENV)/bin/ruff check kinretarget tests benchmarks docs robots
	$(VENV)/bin/ruff format --check kinretarget tests benchmarks docs robots README.md
	$(VENV)/bin/mypy

test: lint
	$(PY) -m pytest -q

bench: $(STAMP)
	$(PY) benchmarks/bench_ik.py

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache .hypothesis
