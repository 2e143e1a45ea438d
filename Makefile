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

# pip byte-compiles every module it installs one file after another (about 34 of the 57 wall s the two
# requirement files take here); compileall does it on every core (15 s).  The modules must be compiled at
# install: where PYTHONDONTWRITEBYTECODE is set (as on this machine) a module left uncompiled is compiled
# again by every process that imports it.  (A failed file, e.g. a package's Python-2 example, stays as it is.)
# wheel: our own packages build in the venv (--no-build-isolation: no throw-away build environment per
# package, 9.5 -> 6.6 s).
PIP_INSTALL := $(BIN)/pip install -q --no-compile
COMPILE := $(BIN)/python -m compileall -q -j 0
$(VENV)/.runtime: requirements.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(PIP_INSTALL) --upgrade pip wheel
	$(PIP_INSTALL) -r requirements.txt
	$(COMPILE) $(VENV)/lib > /dev/null || true
	touch $@

$(VENV)/.dev: requirements-dev.txt requirements.txt $(VENV)/.runtime
	$(PIP_INSTALL) -r requirements-dev.txt
	$(COMPILE) $(VENV)/lib > /dev/null || true
	touch $@

# Non-editable install: pip installs data_files (ament markers, package.xml, lib/<pkg>/<exe>)
# only for a real install.
$(VENV)/.pkgs: $(VENV)/.runtime $(PKG_FILES)
	$(BIN)/python -c "import wheel" 2>/dev/null || $(PIP_INSTALL) wheel  # (a venv made before wheel was in .runtime)
	$(PIP_INSTALL) --no-deps --no-build-isolation --force-reinstall $(PKGS)
	$(COMPILE) $(VENV)/lib/python3*/site-packages/persmon_* > /dev/null || true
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
TESTS ?= tests src/persmon_msgs_json/test src/persmon_planner/test src/persmon_robot/test
TEST_JOBS ?= 4
test: $(VENV)/.pkgs $(VENV)/.dev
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
