# MorphoCopter flight stack: every entry point bootstraps its own pinned virtualenv.
#   make demo   - the main job (see README)
#   make test   - every test
#   make test-quick - the edit-loop tier: no graph runs, no ROS processes (-m 'not slow and not ros')
#   make bench  - the benchmarks in bench/ (printed, never asserted)
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.bootstrap-stamp
PKGS   := $(sort $(wildcard src/*/setup.py))

# DDS stays on this machine; logs go to a throwaway directory (DESIGN.md section 8).
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export ROS_DOMAIN_ID ?= 42
export ROS_LOG_DIR ?= $(CURDIR)/.ros_log
export AMENT_PREFIX_PATH := $(CURDIR)/$(VENV)
export MPLBACKEND := Agg
export PYTHONDONTWRITEBYTECODE := 1

.PHONY: demo test test-quick bench venv lock clean help

help:
	@echo "make demo   run the main job"
	@echo "make test   run every test"
	@echo "make test-quick  the quick tier (no graph runs, no ROS processes)"
	@echo "make bench  run the benchmarks"
	@echo "make lock   re-resolve requirements.in into requirements.lock"

venv: $(STAMP)

$(STAMP): requirements.lock $(PKGS)
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --disable-pip-version-check -r requirements.lock
	$(BIN)/python -m pip install -q --disable-pip-version-check --no-deps --no-build-isolation \
	    $(foreach p,$(PKGS),-e $(dir $(p)))
	touch $(STAMP)

# The simulation in real time (speed 1 is an upper bound: the simulator is in lockstep with the
# stack and slows down when the machine cannot keep up). DEMO_SPEED sets another bound.
DEMO_SPEED ?= 1
demo: $(STAMP)
	$(BIN)/morpho run --speed $(DEMO_SPEED)

test: $(STAMP)
	$(BIN)/python -m pytest

test-quick: $(STAMP)
	$(BIN)/python -m pytest -m 'not slow and not ros' -q

BENCH_STAMP := $(VENV)/.bench-stamp
$(BENCH_STAMP): $(STAMP) requirements-bench.lock
	$(BIN)/python -m pip install -q --disable-pip-version-check -r requirements-bench.lock
	touch $(BENCH_STAMP)

bench: $(BENCH_STAMP)
	$(BIN)/python bench/run_all.py

lock: $(STAMP)
	$(BIN)/python -m pip install -q --dry-run --ignore-installed -r requirements.in --report .lock-report.json
	$(BIN)/python tools/write_lock.py .lock-report.json requirements.lock
	rm -f .lock-report.json

clean:
	rm -rf $(VENV) .ros_log runs .pytest_cache
