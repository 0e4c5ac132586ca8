# Two commands on a fresh machine: `make demo` and `make test`. Both set everything up.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: demo test bench clean

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

$(STAMP): $(PY) pyproject.toml
	$(PY) -m pip install --quiet -e ".[test,cvxpy,bags,ros2,mujoco,sweep,live,gym]"
	$(VENV)/bin/ddmpc-ros2-interfaces      # tf2_msgs, nav2_msgs and bond, which PyPI lacks (about a minute)
	touch $(STAMP)

demo: $(STAMP)
	mkdir -p out
	$(VENV)/bin/ddmpc run sine --plot out/sine.png --json out/sine.json --animate out/sine.gif
	$(VENV)/bin/ddmpc navigate --map examples/maps/rooms.txt --plot out/navigate-rooms.png --json out/navigate-rooms.json
	@echo "figures and metrics written under out/"

test: $(STAMP)
	$(PY) -m pytest -q

bench: $(STAMP)
	$(PY) -m pip install --quiet -e ".[bench]"
	$(VENV)/bin/ddmpc bench tracking --json out/bench-tracking.json
	$(VENV)/bin/ddmpc bench lmpc --json out/bench-lmpc.json
	$(VENV)/bin/ddmpc bench loop --json out/bench-loop.json
	$(VENV)/bin/ddmpc bench nav --json out/bench-nav.json

clean:
	rm -rf $(VENV) out .pytest_cache
