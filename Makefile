# space_id developer entry points. Everything runs from the project-local venv `.venv`,
# which `make venv` creates and keeps in sync with the pinned requirements.

PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
RUFF := $(VENV)/bin/ruff
# two workers, each given whole test modules (a module's fixtures made once), in the order
# test/conftest.py puts them: the modules with slow tests first
PYTEST := $(PY) -m pytest -q -n 2 --dist loadfile --no-loadscope-reorder
# Re-run pip only when one of these changes.
STAMP := $(VENV)/.stamp
# (a new package folder re-runs the editable install, which maps packages by name)
VENV_INPUTS := requirements.txt constraints.txt setup.py setup.cfg package.xml pyproject.toml \
	$(wildcard */__init__.py */*/__init__.py)

export PIP_DISABLE_PIP_VERSION_CHECK := 1

.PHONY: venv check test demo bench docs lint format clean distclean

venv: $(STAMP)

$(STAMP): $(VENV_INPUTS)
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -r requirements.txt -c constraints.txt
	# Editable install of this package; PIP_CONSTRAINT also pins the isolated build env
	# (setuptools, wheel). Console scripts land in $(VENV)/bin.
	PIP_CONSTRAINT=$(CURDIR)/constraints.txt $(PY) -m pip install --no-deps -e .
	# compile the contact narrow phase once into numba's cache (else the first sim does)
	$(PY) -c 'import space_id_sim.narrow_phase'
	touch $@

# The inner loop: ruff and the unit tests (no DDS processes, no long runs), about two minutes.
check: venv
	$(RUFF) check . && $(PYTEST) -m 'not slow and not ros'

# Everything (what CI runs).
test: venv
	$(RUFF) check . && $(PYTEST)

# The main job: the paper cube on the node graph (separate processes over DDS, lockstep),
# recorded to a bag, replayed offline; bag, results.json, plots and logs in runs/demo.
demo: venv
	rm -rf runs/demo
	$(VENV)/bin/space-id demo paper_cube --out runs/demo

bench: venv
	$(PY) benchmarks/run_all.py

# The result tables of docs/ regenerated from the --json outputs under docs/results/.
docs: venv
	$(PY) docs/tables.py

lint: venv
	$(RUFF) check .


format: venv
	$(RUFF) check --fix .
	$(RUFF) format .

clean:
	rm -rf build install log .pytest_cache .ruff_cache .hypothesis *.egg-info
	find . -path ./$(VENV) -prune -o -name __pycache__ -type d -prune -exec rm -rf {} +

distclean: clean
	rm -rf $(VENV)
