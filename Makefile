# The kit's two jobs. Both create .venv from requirements.txt when it is missing or outdated.
#   make reproduce   the notebook series on the quick preset -> runs/quick/ (PRESET=paper for the full run)
#   make test        ruff, then the test suite
VENV ?= .venv
PY := $(VENV)/bin/python
PRESET ?= quick
PYTHON ?= python3

.PHONY: setup reproduce test lint notebooks lab bench clean-runs

$(VENV)/.installed: requirements.txt pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --disable-pip-version-check -r requirements.txt
	touch $@

setup: $(VENV)/.installed

reproduce: setup
	$(PY) -m esd_lib reproduce --preset $(PRESET) --out runs/$(PRESET)

test: setup
	$(VENV)/bin/ruff check .
	$(PY) -m pytest -q --durations=25

lint: setup
	$(VENV)/bin/ruff check .

notebooks: setup  # make (or bring up to date) the git-ignored notebooks/NN_name.ipynb from the committed .py
	$(PY) -c "from esd_lib.reproduce import notebook_series, write_ipynb; \
	[write_ipynb(p, p.parent) for p in notebook_series() if not p.with_suffix('.ipynb').exists()]"  # with language_info
	$(VENV)/bin/jupytext --sync notebooks/[0-9][0-9]_*.py

lab: notebooks  # JupyterLab on the series; saving writes the .ipynb (ignored) and the .py (its text only)
	$(PY) -c "from esd_lib.reproduce import ensure_kernel; ensure_kernel()"  # "Python (ESD kit)"
	# lab-settings/overrides.json: the kit's JupyterLab defaults (a saved notebook keeps its widgets' state)
	$(VENV)/bin/jupyter lab --LabApp.app_settings_dir=$(CURDIR)/lab-settings notebooks/

bench: setup
	$(PY) benchmarks/bench_render.py

clean-runs:
	rm -rf runs
