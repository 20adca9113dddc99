# kinegrade: `make grade` and `make test` set everything up on a fresh clone.
VENV ?= .venv
PY := $(VENV)/bin/python
SUBMISSIONS ?= examples/submissions
OUT ?= grades
JOBS ?= 2
# KINEGRADE_SANDBOX chooses the sandbox as it does for `kinegrade grade`; SANDBOX=... on the command line too.
SANDBOX ?= $(or $(KINEGRADE_SANDBOX),auto)
PYTEST_ARGS ?=
BENCH_ARGS ?=

.PHONY: install lint test test-fast test-deep coverage release check grade bench audit-record clean

$(VENV)/.installed: pyproject.toml grader/__init__.py
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -e '.[grade,test,lint]'
	touch $@

# The students' kernels run from an environment of their own (numpy, matplotlib, ipykernel at the
# grader's versions; nothing of the grader's): `kinegrade kernel-env` makes it inside the venv.
KERNEL_ENV := $(VENV)/kinegrade-kernel
$(KERNEL_ENV)/kinegrade-kernel.json: $(VENV)/.installed
	$(PY) -m grader kernel-env

install: $(VENV)/.installed $(KERNEL_ENV)/kinegrade-kernel.json

lint: install
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy
	$(VENV)/bin/lint-imports --no-logo

# Everything, on every core (pytest-xdist; `--dist loadgroup` keeps each `xdist_group` of tests that watch
# the machine's processes in one process): docs/development.md#the-test-tiers. TEST_JOBS=0 runs in one process.
TEST_JOBS ?= auto
XDIST = $(if $(filter 0,$(TEST_JOBS)),-p no:xdist,-n $(TEST_JOBS) --dist loadgroup)
# Bytecode is kept (__pycache__/, ignored by git) even where PYTHONDONTWRITEBYTECODE is set: without it every
# run's every process compiles the grader again and pytest rewrites the asserts of every test module again
# (seconds of CPU per process, the `python -m grader` the tests start included). Kernels write none (-B).
PYTEST := env -u PYTHONDONTWRITEBYTECODE $(PY) -m pytest
test: install
	$(PYTEST) $(XDIST) $(PYTEST_ARGS)

# The fast tier: no kernel starts, no process (tests/fast_tier.py fails a test that does): under a minute.
test-fast: install
	$(PYTEST) -m "not slow" $(XDIST) $(PYTEST_ARGS)

# `make test` measuring coverage (pytest-cov, across xdist's processes): the figure in docs/development.md.
coverage: install
	$(PYTEST) $(XDIST) --cov=grader --cov-report=term:skip-covered $(PYTEST_ARGS)

# Looking for trouble: hypothesis draws ten times the examples at random (failures kept in .hypothesis/,
# to pin with @example) and the tests run in a random order (the seed is printed: -p randomly
# --randomly-seed=N replays it). `make test` draws the same examples in the same order every run.
test-deep: install
	HYPOTHESIS_PROFILE=deep $(PYTEST) -p randomly $(XDIST) $(PYTEST_ARGS)

release: install
	$(PY) -m grader release

check: install
	$(PY) -m grader check assignments/*.ipynb

# bubblewrap is checked with the system's Python before the install (about 900 MB), with grade's own message.
grade:
	@python3 -I grader/engine/bwrap_check.py '$(SANDBOX)'
	@$(MAKE) --no-print-directory install
	$(PY) -m grader grade $(SUBMISSIONS) --out $(OUT) --jobs $(JOBS) --sandbox $(SANDBOX)

bench: install
	$(PY) benchmarks/bench.py $(BENCH_ARGS)

# The recorded mutation audit of the notebooks too slow to audit in every test run (05's solvers: about 20
# minutes of CPU), and the generated tables of docs/audit.md and README.md: tests/test_audit.py fails when stale.
audit-record: install
	$(PY) tests/audit_record.py

clean:
	rm -rf $(VENV) grades build dist .pytest_cache .hypothesis .mypy_cache .ruff_cache .import_linter_cache *.egg-info
