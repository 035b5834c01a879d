# vsqp-companion: `make demo` and `make test` work on a fresh clone.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
SHIP_DATA ?= ../shared/data/ship_motion

.PHONY: demo demo-offline test lint bench data results clean fault-matrix fuzz train

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

# The test suite also runs the Ray study backend (the optional extra; the demo does not need it).
RAY_STAMP := $(VENV)/.installed-ray
$(RAY_STAMP): $(STAMP)
	$(PY) -m pip install --quiet -e '.[dev,ray]'
	touch $(RAY_STAMP)

# Measured ship records for evaluation (validation only, never training): runs/ship/*.csv
runs/ship/usv.csv runs/ship/spotter.csv &: $(STAMP) tools/import_ship_data.py
	$(PY) -m tools.import_ship_data all --src $(SHIP_DATA) --out-dir runs/ship

data: runs/ship/usv.csv

# The main job: the SITL (airborne over the heaving pad, 2x real time) and the companion
# with the shipped policy over loopback; prints the landing summary and stops both.
demo: $(STAMP)
	$(PY) -m tools.demo

# The baselines and the shipped policy in the offline env (no MAVLink), with the records.
demo-offline: $(STAMP)
	-@$(MAKE) --no-print-directory data
	$(PY) -m training.demo

test: $(RAY_STAMP)
	$(PY) -m ruff check .
	$(PY) -m pytest -q

lint: $(STAMP)
	$(PY) -m ruff check .

bench: $(STAMP)
	$(PY) tools/bench/env_speed.py
	$(PY) tools/bench/sitl_speed.py
	$(PY) tools/bench/companion_latency.py
	$(PY) tools/bench/train_speed.py
	$(PY) tools/bench/pad_accel.py
	$(PY) tools/bench/report_write.py --load-mb 1500

# The shipped policy's recipe from scratch, in one command (training/configs/shipped.chain.yaml).
train: $(STAMP)
	$(PY) -m training.train --config training/configs/shipped.chain.yaml --out runs/shipped --no-progress
	$(PY) -m training.descent --policy runs/shipped/policy.npz  # the shipped file's descent law (not trained)

results: $(STAMP) data
	$(PY) -m tools.make_results

# Reliability: the fault matrix (SITL + fault relay + companion, docs/reliability.md) and the MAVLink fuzzer.
fault-matrix: $(STAMP)
	$(PY) -m tools.fault_matrix --episodes 20 --out runs/fault_matrix --doc docs/reliability.md

fuzz: $(STAMP)
	$(PY) -m tools.fuzz --packets 20000 --json runs/fuzz.json

clean:
	rm -rf $(VENV) runs .pytest_cache .ruff_cache
