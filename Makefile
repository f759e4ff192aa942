# Two entry points: `make demo` (the main job) and `make test` (every test and the linters);
# `make test-fast` runs only the ROS-free unit tier (test/README.md).
# Each creates or updates the project-local virtual environment first, idempotently.

PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
# Discovery stays on this host unless the user says otherwise.
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export AMENT_PREFIX_PATH := $(abspath $(VENV))$(if $(AMENT_PREFIX_PATH),:$(AMENT_PREFIX_PATH),)
export PYTHONDONTWRITEBYTECODE := 1

.PHONY: all venv demo test test-fast lint bench bench-smoke clean

all: test

venv: $(STAMP)

# The editable install registers nothing in the ament index: resonant_ctrl.ament_index writes
# the marker, share/resonant_ctrl and lib/resonant_ctrl/<exe> into the venv, the first prefix of
# AMENT_PREFIX_PATH, so that `ros2 run` and `ros2 launch` find the package (README §1).
$(STAMP): requirements-ros-pypi.txt requirements-dev.txt setup.py package.xml resource/resonant_ctrl \
		resonant_ctrl/ament_index.py
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements-ros-pypi.txt -r requirements-dev.txt
	$(PY) -m pip install --quiet -e .
	$(PY) -m resonant_ctrl.ament_index register --prefix $(abspath $(VENV))
	touch $(STAMP)

DEMO_BAG ?= out/demo

demo: $(STAMP)
	mkdir -p out
	$(VENV)/bin/resonant-ctrl design --lambda-factor 10 --plot out/design_bode.png
	rm -rf $(DEMO_BAG) $(DEMO_BAG)_report $(DEMO_BAG)_frames
	$(VENV)/bin/resonant-ctrl run --mode lockstep --loops 5 --bag $(DEMO_BAG)

# The bytecode of the package and of the test modules, cached in the venv (not in the tree):
# the hundreds of node processes the graph tests start each compile the package otherwise.
CACHED_BYTECODE := PYTHONDONTWRITEBYTECODE= PYTHONPYCACHEPREFIX=$(abspath $(VENV))/pycache

# Every tier, in two runs. First the benchmarks' smoke run (its own ROS domain, figures not
# judged) on one pytest-xdist worker while the other takes the ROS-free tier, the linters and
# test/ros (one node or tool each, ROS domains leased per test); then the whole graphs of
# test/graph one at a time (real-time ones among them, each with the CPUs to itself). One BLAS
# thread per process: OpenBLAS's own threads on 2 busy cores cost more than they give
# (identify's fits, tune's designs).
SMOKE := test/graph/test_bench_smoke.py
test: $(STAMP)
	OPENBLAS_NUM_THREADS=1 $(CACHED_BYTECODE) $(PY) -m pytest -q -n 2 --dist loadfile \
		$(SMOKE) test/unit test/lint test/ros
	OPENBLAS_NUM_THREADS=1 $(CACHED_BYTECODE) $(PY) -m pytest -q test/graph --ignore $(SMOKE)

# The ROS-free tier only (no rclpy, no process): about 25 s on 2 cores (40 s CPU). Two
# pytest-xdist workers (safe here: no process, no ROS), each test file on one of them (its
# module fixtures computed once); one BLAS thread each (OpenBLAS's own threads on busy cores
# make a 3000 x 81 lstsq take 0.8 s instead of 10 ms); the bytecode, the test modules'
# rewritten asserts included, cached in the venv (not in the tree).
test-fast: $(STAMP)
	OPENBLAS_NUM_THREADS=1 $(CACHED_BYTECODE) $(PY) -m pytest -q -n 2 --dist loadfile test/unit

lint: $(STAMP)
	$(PY) -m pytest -q test/lint/test_flake8.py test/lint/test_pep257.py

# Benchmarks (not part of `make test`): bench/results/*.json and the table in
# docs/performance.md; about 10 minutes on 2 cores. `make bench SOAK=600` adds a 600 s soak.
SOAK ?= 0

bench: $(STAMP)
	$(PY) bench/run_all.py --soak $(SOAK)

# Every benchmark with tiny counts, results in a temporary folder (never bench/results): each
# must run and write what bench/schema.py lists. About 2 minutes; `make test` runs it too.
bench-smoke: $(STAMP)
	$(PY) bench/smoke.py

clean:
	rm -rf $(VENV) build install log .pytest_cache out
