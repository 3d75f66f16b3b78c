# `make test` and `make demo` set up .venv from requirements.txt on first use (quick afterwards).
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.dpf-installed
OUT ?= out/demo

.PHONY: venv test timing lint demo bench fuzz soak params clean

$(STAMP): requirements.txt setup.py setup.cfg package.xml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check pip==24.3.1
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements.txt
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	@# ament_python puts executables in lib/dpf_control (for `ros2 run`); also put them on PATH
	@for exe in $(VENV)/lib/dpf_control/*; do ln -sf "../lib/dpf_control/$${exe##*/}" "$(VENV)/bin/"; done
	@touch $(STAMP)

venv: $(STAMP)

lint: venv
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy

test: venv lint
	$(PY) -m pytest

# tests that assert wall-clock figures (replay timing, real-time pacing): not part of make test
timing: venv
	$(PY) -m pytest -m timing -n 0

demo: venv
	$(PY) -m dpf_control.tools.demo --out $(OUT)

bench: venv
	$(PY) -m bench

# the recording soak: the full loop recorded, the recorder SIGKILLed and recovered 20 times in
# 30 minutes (SOAK_ARGS='--duration 600 --kills 8' for a shorter one; not part of make test)
soak: venv
	$(PY) -m bench.soak $(SOAK_ARGS)

# property-based tests with the large profile (over 100,000 cases; not part of `make test`),
# then the wire fuzz of both nodes for WIRE_FUZZ_SECONDS (a new seed, printed; repeat a run with
# DPF_WIRE_FUZZ_SEED=...)
WIRE_FUZZ_SECONDS ?= 180
fuzz: venv
	DPF_HYPOTHESIS_PROFILE=fuzz $(PY) -m pytest -q test/test_properties.py \
		--hypothesis-show-statistics
	DPF_WIRE_FUZZ_SECONDS=$(WIRE_FUZZ_SECONDS) $(PY) -m pytest -q -n 0 test/test_wire_fuzz.py

# rewrite config/controller.yaml and config/sim.yaml from the parameter tables (a test checks them)
params: venv
	$(PY) -m dpf_control.tools.params

clean:
	rm -rf build install log out .pytest_cache
