# The two commands of the README. Each creates the virtual environment it needs.
#
# Which Python: PYTHON, by default the python3 on PATH (any CPython from 3.11 up).
# Another one gets a virtual environment of its own (.venv-<its version>):
#     make test PYTHON=python3.12
#     make demo PYTHON=$$(pyenv root)/versions/3.13.0/bin/python3
PYTHON ?= python3
PYVER  := $(shell $(PYTHON) -c 'import sys; print("%d.%d" % sys.version_info[:2])' 2>/dev/null)
VENV   ?= $(if $(filter python3,$(PYTHON)),.venv,.venv-$(or $(PYVER),$(notdir $(PYTHON))))
BIN    := $(VENV)/bin
OUT    ?= results

BENCH_VENV ?= .venv-bench

.PHONY: demo test lint stability fig5 fig11 fig12 fig13 bench wheel check-wheel clean distclean

$(BIN)/mssr: pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit(sys.version_info < (3, 11))' 2>/dev/null || \
		{ echo "make: PYTHON=$(PYTHON) is not a Python 3.11 or newer that runs here"; exit 1; }
	@echo "make: a virtual environment $(VENV) for $(PYTHON) ($$($(PYTHON) --version 2>&1))"
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test]'
	touch $@

# The main job: navigation on the built-in default scenario (fig. 13's arch run):
# the 3D scan, the map, the plan, the drive with the EKF in the loop.
demo: $(BIN)/mssr
	$(BIN)/mssr navigate --out $(OUT)/demo --overwrite

# The suite in TEST_WORKERS processes (pytest-xdist; 2 by default, CI's cores; 1: one
# process, as `pytest` alone runs it). The real-time tests hold on a loaded machine.
TEST_WORKERS ?= 2

test: $(BIN)/mssr
	@$(BIN)/python -c 'import sys; print("make test: Python", sys.version.split()[0], "in $(VENV)")'
	$(BIN)/python -m pytest -q --durations=12 $(if $(filter-out 1,$(TEST_WORKERS)),-n $(TEST_WORKERS))

# pyflakes, isort and the line length ([tool.ruff] in pyproject.toml); CI runs it
lint: $(BIN)/mssr
	$(BIN)/ruff check .

# The package as a user installs it: a wheel (dist/), installed non-editable into a
# fresh environment of every CPython >= 3.11 found here (or those of CHECK_PYTHONS),
# running mssr experiment fig12 and mssr navigate from an empty folder (CI runs it).
wheel: $(BIN)/mssr
	rm -rf dist
	$(BIN)/pip wheel --quiet --no-deps --wheel-dir dist .

check-wheel: wheel
	$(BIN)/python tools/check_wheel.py dist/mssr_drake-*.whl $(foreach p,$(CHECK_PYTHONS),--python $(p))

stability: $(BIN)/mssr
	$(BIN)/mssr stability --out $(OUT)/stability --overwrite

fig5: $(BIN)/mssr
	$(BIN)/mssr experiment fig5 --out $(OUT)/fig5 --overwrite

fig11: $(BIN)/mssr
	$(BIN)/mssr experiment fig11 --out $(OUT)/fig11 --overwrite

fig12: $(BIN)/mssr
	$(BIN)/mssr experiment fig12 --out $(OUT)/fig12 --overwrite

fig13: $(BIN)/mssr
	$(BIN)/mssr experiment fig13 --out $(OUT)/fig13 --overwrite

# The benchmarks, in a venv of their own: the peers they measure against
# (benchmarks/requirements.txt) are not the package's dependencies.
# Open3D's wheel links libusb-1.0: the libusb-package wheel brings it, so a machine
# without the system's (Debian: libusb-1.0-0) runs them too (benchmarks/peers.py).
$(BENCH_VENV)/bin/python: pyproject.toml benchmarks/requirements.txt
	$(PYTHON) -m venv $(BENCH_VENV)
	$(BENCH_VENV)/bin/pip install --quiet -e . -r benchmarks/requirements.txt
	touch $@

bench: $(BENCH_VENV)/bin/python
	$(BENCH_VENV)/bin/python benchmarks/bench_fig12_closed_loop.py
	$(BENCH_VENV)/bin/python benchmarks/bench_raycast.py
	$(BENCH_VENV)/bin/python benchmarks/bench_ekf.py
	$(BENCH_VENV)/bin/python benchmarks/bench_montecarlo.py
	$(BENCH_VENV)/bin/python benchmarks/bench_navigation.py
	$(BENCH_VENV)/bin/python benchmarks/bench_framework.py
	$(BENCH_VENV)/bin/python benchmarks/bench_lms_codec.py
	$(BENCH_VENV)/bin/python benchmarks/bench_lms_crc.py
	$(BENCH_VENV)/bin/python benchmarks/bench_hw_jitter.py

# clean: what a build leaves (the environments and the results stay: make demo and
# make test work again at once); distclean: those too.
clean:
	rm -rf dist build .pytest_cache

distclean: clean
	rm -rf .venv .venv-* $(BENCH_VENV) $(OUT)
