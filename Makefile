# Every target installs into .venv first when needed (a fresh machine needs only python3.12).
SHELL := /bin/bash
PYTHON_BOOT := $(shell command -v python3.12 >/dev/null 2>&1 && python3.12 --version >/dev/null 2>&1 && echo python3.12 || ls -d /root/.pyenv/versions/3.12*/bin/python3.12 /usr/bin/python3.12 /usr/local/bin/python3.12 2>/dev/null | head -n 1)
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
ARGS ?=
# Test processes: two workers, one per core of a 2-core CPU, where `make test` takes
# about 8 min (461 s, 2 workers, idle cores, 2026-12-25; shared cores take longer). Whole files go to one worker, so each module's compiled fixtures are
# built once.
TEST_WORKERS ?= 2
PYTEST := $(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadfile

.PHONY: install test test-all bench train clean

$(STAMP): pyproject.toml
	@test -n "$(PYTHON_BOOT)" || { echo "python3.12 not found: install Python >= 3.12" >&2; exit 1; }
	@test -x $(PY) || $(PYTHON_BOOT) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev]'
	@touch $(STAMP)

install: $(STAMP)

# CPU only, slow tests skipped (pass ARGS=--runslow to include them; TEST_WORKERS=0 runs in this process).
# Tests compile at LLVM optimisation level 0 (tests/conftest.py says why); D2AC_TEST_XLA_OPT=default lifts that.
test: $(STAMP)
	JAX_PLATFORMS=$${JAX_PLATFORMS:-cpu} $(PYTEST) $(ARGS)

test-all: $(STAMP)
	JAX_PLATFORMS=$${JAX_PLATFORMS:-cpu} $(PYTEST) --runslow $(ARGS)

# CPU-sized; on a GPU: experiments/bench_gpu.sh OUT_DIR STEP... (steps fit 10-min commands; docs/BENCHMARKS.md).
bench: $(STAMP)
	$(PY) experiments/bench_env.py --quick
	$(PY) experiments/bench.py $(ARGS)

train: $(STAMP)
	$(PY) -m d2ac_jax.train --config configs/quickstart.yaml $(ARGS)

clean:
	rm -rf $(VENV) .pytest_cache
