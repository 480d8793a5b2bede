# Two commands set everything up on a fresh machine: `make demo` and `make test`.
# Both create the virtual environment in .venv and install kinretarget into it when needed.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.kinretarget-installed

.PHONY: demo test test-latest lock lint bench clean

# installs come from the lock (requirements.lock: pip constraints), so every machine runs the same versions
$(STAMP): pyproject.toml requirements.lock
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -c requirements.lock -e ".[dev,batch,view,browser]"
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/kinretarget demo

lint: $(STAMP)
	$(VENV)/bin/ruff check kinretarget tests benchmarks docs robots grids
	$(VENV)/bin/ruff format --check kinretarget tests benchmarks docs robots grids README.md
	$(VENV)/bin/mypy

# one worker per core, a test file per worker (module fixtures load once); branch coverage, with the floor
# of pyproject.toml's [tool.coverage.report] fail_under
COVERAGE := --cov=kinretarget --cov-branch --cov-report=term:skip-covered
test: lint
	$(PY) -m pytest -q -n auto --dist loadfile $(COVERAGE)

# the suite on the newest versions the open ranges allow (drift is seen here before users see it)
test-latest:
	rm -rf .venv-latest
	$(PYTHON) -m venv .venv-latest
	.venv-latest/bin/python -m pip install --quiet --upgrade pip
	.venv-latest/bin/python -m pip install --quiet --upgrade -e ".[dev]"
	.venv-latest/bin/python -m pytest -q -n auto --dist loadfile $(COVERAGE)

# a new lock: the newest versions, resolved in a clean environment, frozen
lock:
	rm -rf .venv-lock
	$(PYTHON) -m venv .venv-lock
	.venv-lock/bin/python -m pip install --quiet --upgrade pip
	.venv-lock/bin/python -m pip install --quiet -e ".[dev,bench,batch,view,browser]"
	{ head -n 3 requirements.lock; .venv-lock/bin/python -m pip freeze --exclude-editable | grep -v '^kinretarget'; } > requirements.lock.tmp
	mv requirements.lock.tmp requirements.lock
	rm -rf .venv-lock

bench: $(STAMP)
	$(PY) benchmarks/bench_ik.py

clean:
	rm -rf $(VENV) .venv-latest .venv-lock .pytest_cache .mypy_cache .ruff_cache .hypothesis .coverage .coverage.*
