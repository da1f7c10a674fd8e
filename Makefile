# The kit's two jobs. Both create .venv from requirements.txt when it is missing or outdated.
#   make reproduce   the notebook series on the quick preset -> runs/quick/ (PRESET=paper for the full run)
#   make test        ruff, then the test suite
VENV ?= .venv
PY := $(VENV)/bin/python
PRESET ?= quick
PYTHON ?= python3

.PHONY: setup reproduce test lint sync-notebooks bench clean-runs

$(VENV)/.installed: requirements.txt pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --disable-pip-version-check -r requirements.txt
	touch $@

setup: $(VENV)/.installed

reproduce: setup
	$(PY) -m esd_lib reproduce --preset $(PRESET) --out runs/$(PRESET)

test: setup
	$(VENV)/bin/ruff check .
	$(PY) -m pytest -q

lint: setup
	$(VENV)/bin/ruff check .

sync-notebooks: setup  # after editing notebooks/NN_name.py (or .ipynb) outside JupyterLab
	$(VENV)/bin/jupytext --sync notebooks/[0-9][0-9]_*.py

bench: setup
	$(PY) benchmarks/bench_render.py

clean-runs:
	rm -rf runs
