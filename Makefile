# The two commands of the README. Each creates the virtual environment it needs.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
OUT    ?= results

BENCH_VENV ?= .venv-bench

.PHONY: demo test stability fig5 fig11 fig12 fig13 bench clean

$(BIN)/mssr: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test]'
	touch $@

# The main job: navigation on the built-in default scenario (fig. 13's arch run):
# the 3D scan, the map, the plan, the drive with the EKF in the loop.
demo: $(BIN)/mssr
	$(BIN)/mssr navigate --out $(OUT)/demo

test: $(BIN)/mssr
	$(BIN)/python -m pytest -q

stability: $(BIN)/mssr
	$(BIN)/mssr stability --out $(OUT)/stability

fig5: $(BIN)/mssr
	$(BIN)/mssr experiment fig5 --out $(OUT)/fig5

fig11: $(BIN)/mssr
	$(BIN)/mssr experiment fig11 --out $(OUT)/fig11

fig12: $(BIN)/mssr
	$(BIN)/mssr experiment fig12 --out $(OUT)/fig12

fig13: $(BIN)/mssr
	$(BIN)/mssr experiment fig13 --out $(OUT)/fig13

# The benchmarks, in a venv of their own: the peers they measure against
# (benchmarks/requirements.txt) are not the package's dependencies.
# Open3D's wheel needs the system's libusb-1.0 (Debian: libusb-1.0-0).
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
	$(BENCH_VENV)/bin/python benchmarks/bench_lms_codec.py
	$(BENCH_VENV)/bin/python benchmarks/bench_hw_jitter.py

clean:
	rm -rf $(VENV) $(BENCH_VENV) $(OUT) .pytest_cache
