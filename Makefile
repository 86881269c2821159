# Two commands do all the set-up they need on a fresh machine with Python 3.11 and pip:
#   make demo   the main job on the shipped default
#   make test   the whole suite (lint + pytest)
# Both create or refresh .venv (pins: requirements.txt) and install this package into it (pip -e).
# pip runs with -qq: errors are shown, warnings (e.g. of a machine-wide pip.conf) are not.

SHELL := /bin/bash
PYTHON ?= $(shell command -v python3.11 >/dev/null 2>&1 && echo python3.11 || echo python3)
VENV := .venv
VENV_PYTHON := $(VENV)/bin/python
STAMP := $(VENV)/.grasp_ik_ros.stamp
PIP_INSTALL := $(VENV_PYTHON) -m pip --disable-pip-version-check install -qq --progress-bar off
PYTEST_ARGS ?=
BENCH_ARGS ?=

# DDS stays on loopback. The test session picks a domain of its own (test/conftest.py); demo and
# bench get one derived from make's process id unless ROS_DOMAIN_ID is given.
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
ifeq ($(strip $(ROS_DOMAIN_ID)),)
RUN_DOMAIN_ID := $(shell echo $$(( PPID % 101 + 1 )))
else
RUN_DOMAIN_ID := $(ROS_DOMAIN_ID)
endif

.PHONY: all venv test lint demo bench clean distclean
all: test

venv: $(STAMP)

$(STAMP): requirements.txt setup.py setup.cfg
	@if ! $(VENV_PYTHON) -c 'import sys' >/dev/null 2>&1; then \
		echo "creating $(VENV) with $(PYTHON)"; \
		rm -rf $(VENV) && $(PYTHON) -m venv $(VENV); \
	fi
	@echo "installing requirements.txt and grasp_ik_ros (pip -e) into $(VENV) ..."
	@$(PIP_INSTALL) -r requirements.txt
	@$(PIP_INSTALL) --no-deps -e .
	@touch $@

lint: $(STAMP)
	$(VENV_PYTHON) -m ruff check .

# Lint, then the whole suite; both always run, and either failing fails the target.
test: $(STAMP)
	@status=0; \
	$(VENV_PYTHON) -m ruff check . || status=1; \
	$(VENV_PYTHON) -m pytest $(PYTEST_ARGS) test || status=1; \
	exit $$status

demo: $(STAMP)
	ROS_DOMAIN_ID=$(RUN_DOMAIN_ID) $(VENV_PYTHON) -m grasp_ik_ros.ros.demo

bench: $(STAMP)
	ROS_DOMAIN_ID=$(RUN_DOMAIN_ID) $(VENV_PYTHON) -m grasp_ik_ros.bench.report $(BENCH_ARGS)
	$(VENV_PYTHON) -m grasp_ik_ros.bench.spatial | tee bench_results/spatial.txt
	$(VENV_PYTHON) -m grasp_ik_ros.bench.imitation3d | tee bench_results/imitation3d.txt
	$(VENV_PYTHON) -m grasp_ik_ros.bench.collisions | tee bench_results/collisions.txt
	$(VENV_PYTHON) -m grasp_ik_ros.bench.stability | tee bench_results/stability.txt
	$(VENV_PYTHON) -m grasp_ik_ros.bench.first_solve | tee bench_results/first_solve.txt
	$(VENV_PYTHON) -m grasp_ik_ros.bench.preferences | tee bench_results/preferences.txt
	$(VENV_PYTHON) -m grasp_ik_ros.bench.throughput | tee bench_results/throughput.txt

clean:
	rm -rf build install log *.egg-info .pytest_cache .ruff_cache
	find . -path ./$(VENV) -prune -o -name __pycache__ -type d -prune -exec rm -rf {} +

distclean: clean
	rm -rf $(VENV)
