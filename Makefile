# tether_planner developer entry points.  Everything runs from a project-local
# virtualenv that this Makefile creates and keeps up to date by itself.
#
#   make run     end-to-end demo with the default configuration
#   make test    the whole test suite   (extra pytest args: PYTEST_ARGS="-k foo")
#   make unit    the unit tier alone: numeric core, CLI, msg_adapters (no ROS nodes), in seconds
#   make lint    ruff check and ruff format --check (ruff.toml: pycodestyle, pyflakes, isort,
#                bugbear, numpy docstrings; `ruff format .` fixes the layout)
#   make bench   benchmarks
#   make colcon  check that `colcon build` installs the package the ROS way
#   make clean   remove build products (keeps the venv; `make distclean` drops it)

VENV ?= .venv
PYTHON ?= python3
PYTEST_ARGS ?=
DEMO_ARGS ?=

ROS_PIP_PACKAGES := "ros-jazzy-rclpy[fastrtps]" ros-jazzy-common-interfaces \
	numpy scipy numba matplotlib pytest hypothesis pyyaml \
	dask distributed pyarrow threadpoolctl

# The official ros2 command line (jazzy wheels, not on PyPI) for test/test_ros2_cli.py, which runs the
# README's ros2 commands and skips without it. These machines and CI keep it in ../shared next to the
# clone (/work/shared for a clone at /work/<name>); a clone elsewhere finds /work/shared, and
# ROS2CLI_WHEELS=DIR overrides. Nothing is installed when no candidate holds the wheels.
ROS2CLI_WHEELS ?=
ROS2CLI_CANDIDATES := $(ROS2CLI_WHEELS) ../shared/tools/ros2cli ../../shared/tools/ros2cli /work/shared/tools/ros2cli
ROS2CLI_DIR := $(firstword $(foreach d,$(ROS2CLI_CANDIDATES),$(if $(wildcard $(d)/ros2cli-*.whl),$(d))))
PIP := $(VENV)/bin/python -m pip --disable-pip-version-check

# DDS discovery must stay on loopback for every process any recipe starts.
# (The per-session ROS_DOMAIN_ID is chosen in test/conftest.py.)
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST

DEPS_STAMP := $(VENV)/.tether_planner-deps.stamp
PROJECT_STAMP := $(VENV)/.tether_planner-project.stamp
ROS2CLI_STAMP := $(if $(ROS2CLI_DIR),$(VENV)/.tether_planner-ros2cli.stamp)

.PHONY: all venv test unit lint run bench colcon clean distclean
.DEFAULT_GOAL := test

all: test

venv: $(PROJECT_STAMP)

$(VENV)/bin/python:
	$(PYTHON) -m venv $(VENV)

# Third-party dependencies: installed once per venv (pip is idempotent, so a
# venv made by hand is simply completed, and a package added to the list above arrives).
# Delete the stamp to force a re-run.
$(DEPS_STAMP): Makefile | $(VENV)/bin/python
	$(PIP) install -q $(ROS_PIP_PACKAGES)
	touch $@

# The project itself, editable; re-run when its packaging metadata changes or
# a new top-level package appears (setuptools' editable finder maps the
# top-level packages it saw at install time).  setup.cfg's [install]
# install_scripts (for `ros2 run`) does not apply here: pip builds a PEP 660
# wheel, and a wheel's console scripts go to $(VENV)/bin.
$(PROJECT_STAMP): $(DEPS_STAMP) setup.py setup.cfg package.xml \
		$(wildcard */__init__.py)
	$(PIP) install -q -e .
	touch $@

# --no-deps: the wheels' own requirements (rclpy, the message packages) come from the ROS wheels above;
# ros2cli's pure-Python ones from PyPI.
$(VENV)/.tether_planner-ros2cli.stamp: $(DEPS_STAMP) $(wildcard $(ROS2CLI_DIR)/*.whl)
	$(PIP) install -q pyyaml psutil packaging
	$(PIP) install -q --no-deps $(wildcard $(ROS2CLI_DIR)/*.whl)
	touch $@

# Compiles the numba kernels when their cache is stale (after an install or an edit), so
# no test or node is the first caller, and rebuilds the ahead-of-time kernels from them
# (tether_planner/compiled.py: a process then starts without numba); a no-op in about
# 0.1 s otherwise.
WARM_UP := $(VENV)/bin/python -m tether_planner.warm_up

test: $(PROJECT_STAMP) $(ROS2CLI_STAMP)
	@$(WARM_UP)
	@$(VENV)/bin/python -m pytest -q test $(PYTEST_ARGS); rc=$$?; \
	if [ $$rc -eq 5 ]; then \
		echo "make test: ERROR: pytest collected no tests (exit 5)" >&2; \
	fi; \
	exit $$rc

# The unit tier: every test not marked `ros`, `slow` or `reliability` (test/conftest.py marks them).
unit: $(PROJECT_STAMP)
	@$(WARM_UP)
	@$(VENV)/bin/python -m pytest -q test -m "not ros and not slow and not reliability" $(PYTEST_ARGS)

# ruff, pinned: a new ruff release adds rules and findings, so it is upgraded on purpose (here).
# A development tool, not a dependency of the package: installed by this target only.
RUFF_VERSION := 0.17.7
LINT_STAMP := $(VENV)/.tether_planner-lint.stamp
$(LINT_STAMP): Makefile | $(VENV)/bin/python
	$(PIP) install -q ruff==$(RUFF_VERSION)
	touch $@

lint: $(LINT_STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

run: $(PROJECT_STAMP)
	@$(WARM_UP)
	$(VENV)/bin/tether-demo $(DEMO_ARGS)

# casadi (the collocation peer) is a benchmark-only dependency: installed here,
# not by `venv`, so the planner and its tests never need it.
BENCH_STAMP := $(VENV)/.tether_planner-bench.stamp
$(BENCH_STAMP): | $(VENV)/bin/python
	$(PIP) install -q casadi
	touch $@

bench: $(PROJECT_STAMP) $(BENCH_STAMP)
	@$(WARM_UP)
	$(VENV)/bin/python bench/run_all.py

colcon:
	PYTHON=$(PYTHON) bash scripts/colcon_check.sh

clean:
	rm -rf build install log out .pytest_cache .hypothesis *.egg-info tether_planner/_aot_kernels*
	find . -path ./$(VENV) -prune -o -name __pycache__ -type d -prune \
		-exec rm -rf {} + 2>/dev/null || true
	rm -f $(PROJECT_STAMP)

distclean: clean
	rm -rf $(VENV)
