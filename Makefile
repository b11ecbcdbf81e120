# Two entry points for users: `make demo` and `make test`. Both build .venv first.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test test-slow lint format bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --upgrade pip
	# The CPU wheel first: an unpinned torch pulls a multi-GB CUDA build.
	$(PY) -m pip install torch==2.13.0
	$(PY) -m pip install -e ".[dev]"
	touch $(STAMP)

# The main job on the built-in default: synthesise the default sequence (once),
# track it with the default filter (PARTITIONED ANNEALED, torchhmc's own), print where the
# outputs are, the error and the search diagnostic.
demo: $(STAMP)
	$(VENV)/bin/torchhmc-draw out=outputs/demo/model overwrite=true
	$(VENV)/bin/torchhmc-track data=default budget=1000 out=outputs/demo/track overwrite=true

# One worker per core (pytest-xdist), at most four (each holds torch, numba and its
# test scenes: a large machine must not run out of memory), a test file per worker so
# its module fixtures are built once; each worker's pools take one thread, so the
# workers share the cores rather than oversubscribe them (torchhmc/threads.py reads
# OMP_NUM_THREADS).
TEST_WORKERS ?= $(shell $(PYTHON) -c "import os; n = len(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity') else os.cpu_count() or 1; print(min(4, n))")
# The numba kernel's two versions (float32, float64 poses) are compiled first, at the same
# time, into numba's disk cache (about a minute on a fresh clone, a few seconds once
# cached), then the fit move's steps (10 s): else every worker compiles them itself.
test: $(STAMP)
	OMP_NUM_THREADS=1 $(PY) -m torchhmc.cues.counts_numba float32 float64
	OMP_NUM_THREADS=1 $(PY) -m torchhmc.pipeline.linear_descent_numba
	OMP_NUM_THREADS=1 $(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadfile

# The slow tests run with the optional person segmenter (docs/observe.md: the LiteRT
# runtime, and the mediapipe wheel for its models only, without its dependencies).
SEGMENT_STAMP := $(VENV)/.segment

$(SEGMENT_STAMP): $(STAMP)
	$(PY) -m pip install -e ".[segment]"
	$(PY) -m pip install --no-deps mediapipe==0.10.14
	touch $(SEGMENT_STAMP)

test-slow: $(SEGMENT_STAMP)
	$(PY) -m pytest -q -m slow

lint: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m ruff format --check .

format: $(STAMP)
	$(PY) -m ruff format .
	$(PY) -m ruff check --fix .

bench: $(STAMP)
	$(PY) scripts/bench_kinematics.py

clean:
	rm -rf $(VENV) outputs build *.egg-info
