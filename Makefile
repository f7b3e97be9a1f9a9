# Two commands do everything on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: all venv demo test bench clean

all: venv

$(STAMP): requirements.txt requirements-dev.txt setup.py
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --upgrade --quiet 'pip>=23' 'setuptools<80' wheel
	$(PY) -m pip install --quiet -r requirements-dev.txt
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	# compile the fast kernels into numba's cache once, at install, not at the twin's first start
	$(PY) -c 'from floating_bridge_twin.core.engines.warm import warm_up; warm_up(bem=True)'
	touch $(STAMP)

venv: $(STAMP)

## Run the twin on the bundled default and write a summary (see README).
demo: $(STAMP)
	$(PY) -m floating_bridge_twin.cli.demo --out out/demo

## Run the full test suite: two xdist workers, then the wall-clock-timed tests alone.
## One BLAS thread per worker: two workers with OpenBLAS's default two threads each on
## two cores made the bem realisation's fit 13.7 s instead of 1.8 s (docs/validation.md).
## --dist loadgroup: the tests sharing a module-scoped fixture (a twin's recording, a
## built wheel) run on one worker, so it is built once (test/conftest.py; phase times in
## benchmarks/README.md, "Test-suite time").
test: $(STAMP)
	OPENBLAS_NUM_THREADS=1 $(PY) -m pytest -q -p no:cacheprovider -n 2 --dist loadgroup -m 'not serial' test
	$(PY) -m pytest -q -p no:cacheprovider -m serial test

bench: $(STAMP)
	$(PY) benchmarks/bench_step.py

clean:
	rm -rf $(VENV) build install log out *.egg-info
