# ContactEdit — see README.md.  Everything installs itself into .venv.
PYTHON ?= python3.11
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
PYTHONS ?= 311 313

.PHONY: demo test test-blender build bench assets pictures clean

$(STAMP): requirements-dev.txt requirements-ext.txt
	@command -v $(PYTHON) >/dev/null || { echo "Python 3.11 is required (bpy 5.0.1 is built for it): install python3.11 or run 'make PYTHON=/path/to/python3.11 ...'"; exit 1; }
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements-dev.txt
	$(PY) -m pip install --quiet --no-deps -r requirements-ext.txt
	@touch $(STAMP)

demo: $(STAMP)
	$(PY) scripts/demo.py --out out

test: $(STAMP)
	$(PY) -m pytest -q -n 2 --dist loadgroup --no-loadscope-reorder tests

# BLENDER=/path/to/blender[:/other/blender]: the Blenders to test in (tests/blender/blenders.py)
test-blender: $(STAMP)
	BLENDER="$(BLENDER)" $(PY) -m pytest -q tests/blender

build: $(STAMP)
	$(PY) scripts/build_extension.py --pythons $(PYTHONS)

bench: $(STAMP)
	$(PY) bench/core.py --write docs/benchmarks.md
	$(PY) bench/grasp.py --write docs/benchmarks.md
	$(PY) bench/models.py --write docs/benchmarks.md
	$(PY) bench/interactive.py --write docs/benchmarks.md
	$(PY) bench/sim.py --write docs/benchmarks.md
	$(PY) bench/retarget.py --write docs/benchmarks.md
	$(PY) bench/batch.py --write docs/benchmarks.md
	$(PY) bench/animation.py --write docs/benchmarks.md
	$(PY) bench/contact_mpc.py --write docs/benchmarks.md

pictures: $(STAMP)
	$(PY) scripts/render_models.py

assets: $(STAMP)
	$(PY) assets/build.py

clean:
	rm -rf build dist out .pytest_cache
