# persmon: two commands on a fresh machine — `make demo` and `make test`.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
BIN := $(abspath $(VENV))/bin
PKGS := src/persmon_msgs_json src/persmon_planner src/persmon_robot
PKG_FILES := $(shell find $(PKGS) -type f -not -path '*/__pycache__/*' -not -name '*.pyc' 2>/dev/null)
# Environment every ROS process needs in the venv: the ament index lives in the venv prefix,
# DDS stays on this host, logs go to out/.
export AMENT_PREFIX_PATH := $(abspath $(VENV))
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export ROS_LOG_DIR := $(abspath out/ros_log)
export HOME ?= $(abspath out/home)
export PATH := $(BIN):$(PATH)
export MPLBACKEND := Agg

.PHONY: demo test lint bench venv clean docs

# One OpenBLAS thread per process for the demo and the tests (unless set): numpy's OpenBLAS starts a thread per
# core at import and stops it at exit, about 120 CPU ms of each of the suite's hundreds of node and CLI processes
# (`import numpy`: 343 -> 217 ms, median of 20), and four pytest workers on two cores gain nothing from more.
demo test: export OPENBLAS_NUM_THREADS ?= 1

# uv installs the requirements in about 12 s here, pip in about 45 (it resolves, unpacks and copies one
# package after another); pip itself only installs uv.  PYTHONDONTWRITEBYTECODE is set on some machines
# (this one): a module left uncompiled is then compiled again by every process that imports it (0.5 CPU s
# for each robot process), so it is cleared here and each module is compiled once, by the first process
# that imports it.  Compiling the whole venv instead (compileall -j 0) took 22 wall s, most of it on
# modules no process imports.  The last step imports what every node imports, so the first team started
# (8 processes at once) does not compile the same modules 8 times.
export PYTHONDONTWRITEBYTECODE :=
WARM := import matplotlib.pyplot, persmon_planner.demo, persmon_robot.robot_node, persmon_robot.fleet_node, \
  persmon_robot.base_sim_node; from persmon_planner.nodes import clock_node, planner_node, monitor_node, world_node, viz_node
UV_INSTALL := $(BIN)/uv pip install -q --python $(BIN)/python
$(BIN)/uv:
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q uv

$(VENV)/.runtime: requirements.txt | $(BIN)/uv
	$(UV_INSTALL) -r requirements.txt
	touch $@

$(VENV)/.dev: requirements-dev.txt requirements.txt $(VENV)/.runtime | $(BIN)/uv
	$(UV_INSTALL) -r requirements-dev.txt
	$(BIN)/python -c "import pytest, xdist, hypothesis, pytest_timeout"
	touch $@

# Non-editable install: data_files (ament markers, package.xml, lib/<pkg>/<exe>) are installed only by a
# real install.
$(VENV)/.pkgs: $(VENV)/.runtime $(PKG_FILES) | $(BIN)/uv
	$(UV_INSTALL) --no-deps --reinstall $(PKGS)
	$(BIN)/python -c "$(WARM)"
	touch $@

venv: $(VENV)/.pkgs

## demo: the default patrol scenario end to end (clock, planner, robots, monitor as processes)
demo: $(VENV)/.pkgs
	mkdir -p out
	ROS_DOMAIN_ID=$${ROS_DOMAIN_ID:-$$(( RANDOM % 100 + 1 ))} $(BIN)/persmon demo $(DEMO_ARGS)

## test: every test (library, nodes in-process and as processes, colcon build);
## TESTS=... runs a subset, PYTEST_ARGS=... adds pytest options, TEST_JOBS=N runs N pytest-xdist
## workers (0: no xdist). Each test holds its own ROS domain (tests/conftest.py), so workers do not
## hear each other; tests marked xdist_group run one after another on one worker (--dist loadgroup).
ALL_TESTS := tests src/persmon_msgs_json/test src/persmon_planner/test src/persmon_robot/test
TESTS ?= $(ALL_TESTS)
TEST_JOBS ?= 4
# One collection of the suite before the workers start: they would each compile the modules the tests import
# (a fresh venv: 14 CPU s a collection, 4 once compiled); this compiles them once.
$(VENV)/.warm: $(VENV)/.pkgs $(VENV)/.dev
	$(BIN)/python -m pytest --collect-only -q -p no:cacheprovider -p no:xdist $(ALL_TESTS) > /dev/null || true
	touch $@

test: $(VENV)/.pkgs $(VENV)/.dev $(VENV)/.warm
	mkdir -p out
	ROS_DOMAIN_ID=$${ROS_DOMAIN_ID:-$$(( RANDOM % 100 + 101 ))} $(BIN)/python -m pytest \
	  $(if $(filter 0,$(TEST_JOBS)),-p no:xdist,-n $(TEST_JOBS) --dist loadgroup) $(TESTS) $(PYTEST_ARGS); \
	  rc=$$?; echo $$rc > out/pytest.rc; exit $$rc

## docs: the documentation site (MkDocs) in out/site; fails on any warning (as CI runs it)
docs: $(VENV)/.pkgs $(VENV)/.dev
	cp bench/README.md docs/benchmarks.md
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

lint: $(VENV)/.dev
	$(BIN)/ruff check src tests bench

bench: $(VENV)/.pkgs
	$(BIN)/python bench/run_all.py $(BENCH_ARGS)

clean:
	rm -rf $(VENV) out ros2_ws/build ros2_ws/install ros2_ws/log
