# Two commands on a fresh machine: `make demo` and `make test`. Both set everything up.
# `make test-fast`: the quick tests (under a minute); `make docs`: the docs site into out/site/.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
# DAQP's C compiled for this machine's CPU (AVX2 and FMA where it has them) in place of PyPI's generic
# wheel: the QP's factor update is most of a controller step, and the real-time NMPC's step is 1.4x
# faster at N = 20 and 1.9x at N = 40 with it (docs/how-to/benchmarks.md, "DAQP built here"). The
# venv is then for this CPU. DAQP_NATIVE=0, or a machine without a C compiler, keeps the wheel.
DAQP_NATIVE ?= 1
NATIVE := $(VENV)/.daqp-$(DAQP_NATIVE)

.PHONY: demo test test-fast docs bench clean

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

$(STAMP): $(PY) pyproject.toml
	$(PY) -m pip install --quiet -e ".[test,cvxpy,bags,ros2,mujoco,sweep,live,gym,docs]"
	$(VENV)/bin/ddmpc-ros2-interfaces      # tf2_msgs, nav2_msgs and bond, which PyPI lacks (about a minute)
	$(VENV)/bin/ddmpc warmup               # numba's kernels compiled once, not on each first run (about a minute)
	touch $(STAMP)

$(NATIVE): $(STAMP)
	@version=$$($(PY) -c "import importlib.metadata as m; print(m.version('daqp'))"); \
	if [ "$(DAQP_NATIVE)" = 1 ] && cc --version >/dev/null 2>&1; then \
	  echo "DAQP $$version: building its C for this CPU (about 30 s; DAQP_NATIVE=0 keeps PyPI's wheel)"; \
	  CFLAGS="-O3 -march=native" $(PY) -m pip install --quiet --force-reinstall --no-deps --no-binary daqp \
	    "daqp==$$version" || echo "DAQP: the build from source failed; PyPI's wheel kept"; \
	else \
	  $(PY) -m pip install --quiet --force-reinstall --no-deps --only-binary daqp "daqp==$$version"; fi
	rm -f $(VENV)/.daqp-*
	$(PY) -c "from ddmpc.control.qp import daqp_build; print(daqp_build())" > $(NATIVE).tmp
	@echo "DAQP: $$(cat $(NATIVE).tmp)"
	mv $(NATIVE).tmp $(NATIVE)    # what was installed (a test checks that nothing replaced it)

demo: $(NATIVE)
	mkdir -p out
	$(VENV)/bin/ddmpc run sine --plot out/sine.png --json out/sine.json --animate out/sine.gif
	$(VENV)/bin/ddmpc navigate --map examples/maps/rooms.txt --plot out/navigate-rooms.png --json out/navigate-rooms.json
	@echo "figures and metrics written under out/"

# three workers on the two cores: the ROS 2 graph tests spend most of their time waiting on robots
# that drive in real time, so a third worker fills the idle CPU (measured: 401 s with -n 2, 361 s
# with -n 3 on an idle 2-core machine); the Dask clusters one at a time on one worker (tests/conftest.py)
PARALLEL := -n 3 --dist loadgroup

test: $(NATIVE)
	$(PY) -m pytest -q $(PARALLEL) --durations=15

# the edit-and-check loop: no ROS 2 graph, Dask cluster, physics or slow test; a tenth of the fuzz
test-fast: $(NATIVE)
	DDMPC_FUZZ_SCALE=0.1 $(PY) -m pytest -q $(PARALLEL) -m "not slow and not ros2 and not dask and not physics"

$(VENV)/.docs-installed: $(STAMP) pyproject.toml
	$(PY) -m pip install --quiet -e ".[docs]"
	touch $(VENV)/.docs-installed

docs: $(VENV)/.docs-installed
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs build --strict --site-dir out/site

bench: $(NATIVE)
	$(PY) -m pip install --quiet -e ".[bench]"
	$(VENV)/bin/ddmpc bench tracking --json out/bench-tracking.json
	$(VENV)/bin/ddmpc bench lmpc --json out/bench-lmpc.json
	$(VENV)/bin/ddmpc bench loop --json out/bench-loop.json
	$(VENV)/bin/ddmpc bench nav --json out/bench-nav.json

clean:
	rm -rf $(VENV) out .pytest_cache
