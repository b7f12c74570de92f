# The README's two commands: `make demo` and `make test`. Each creates .venv if missing and
# installs what it needs, so both work on a fresh clone.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
OUT    ?= out/demo

.PHONY: demo test lint typecheck unit vcan bench clean

# The kernels that setup.py compiles (hil/native.py): an edit rebuilds them.
NATIVE := controller/law_kernel.py plant_emulator/rk4_kernel.py hil/can/codec_kernel.py

$(VENV)/.installed: pyproject.toml setup.py $(NATIVE)
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test]'
	touch $@

demo: $(VENV)/.installed
	$(VENV)/bin/hil demo --out $(OUT)

test: $(VENV)/.installed lint typecheck unit vcan

lint: $(VENV)/.installed
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

typecheck: $(VENV)/.installed
	$(VENV)/bin/mypy

unit: $(VENV)/.installed
	$(PY) -m pytest -q

# Benchmarks (plain scripts, not part of `make test`; figures in docs/performance.md).
# About 3 minutes; BENCH_JITTER_S shortens the 60 s real-time run.
BENCH_JITTER_S ?= 60
bench: $(VENV)/.installed
	$(PY) benchmarks/bench_law.py
	$(PY) benchmarks/bench_codec.py --functions
	$(PY) benchmarks/bench_cycle.py
	$(PY) benchmarks/bench_cycle.py --freeze-gc
	$(PY) benchmarks/bench_cycle.py --freeze-gc --scenario tilt --duration 10
	$(PY) benchmarks/bench_jitter.py --duration $(BENCH_JITTER_S) --freeze-gc
	$(PY) benchmarks/bench_emulator.py
	$(PY) benchmarks/bench_scenario.py
	$(PY) benchmarks/bench_pump.py
	$(PY) benchmarks/bench_mcap_write.py
	$(PY) benchmarks/bench_host.py
	-$(PY) benchmarks/bench_host_latency.py --duration $(BENCH_JITTER_S)

vcan: $(VENV)/.installed
	bash scripts/run-vcan-tests.sh

clean:
	rm -rf $(VENV) out build .mypy_cache .ruff_cache .pytest_cache
	rm -f $(foreach k,$(NATIVE:.py=),$(k)*.so $(k).native-sha256)
