# vsqp-companion: `make demo` and `make test` work on a fresh clone.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
SHIP_DATA ?= ../shared/data/ship_motion

.PHONY: demo test lint bench data clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

# Measured ship records for evaluation (validation only, never training): runs/ship/*.csv
runs/ship/usv.csv runs/ship/spotter.csv &: $(STAMP) tools/import_ship_data.py
	$(PY) -m tools.import_ship_data all --src $(SHIP_DATA) --out-dir runs/ship

data: runs/ship/usv.csv

demo: $(STAMP)
	-@$(MAKE) --no-print-directory data
	$(PY) -m training.demo

test: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m pytest -q

lint: $(STAMP)
	$(PY) -m ruff check .

bench: $(STAMP)
	$(PY) tools/bench/env_speed.py

clean:
	rm -rf $(VENV) runs .pytest_cache .ruff_cache
