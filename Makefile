# Two commands on a fresh machine: `make demo` (the main job) and `make test` (the suite).
# Both create .venv and install the pinned dependencies first; both are idempotent.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
AMENT := $(VENV)/.ament-prefix
# DDS on loopback only; AMENT_PREFIX_PATH lets ament_index find the wheels' share/ folders and
# this package (see $(AMENT)).
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export AMENT_PREFIX_PATH := $(CURDIR)/$(VENV)$(if $(AMENT_PREFIX_PATH),:$(AMENT_PREFIX_PATH))
export MPLBACKEND := Agg

.PHONY: setup demo test check lint docs reference bench bench-batch clean

setup: $(STAMP) $(AMENT)

$(STAMP): requirements.txt constraints.txt setup.py
	@# constraints.txt is a Python 3.11 freeze: refuse another interpreter with a clear reason.
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info[:2] == (3, 11) else \
	  "make: the pinned set (constraints.txt) is for Python 3.11; $(PYTHON) is " + sys.version.split()[0] + \
	  ": run make PYTHON=python3.11")'
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements.txt -c constraints.txt
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	@# setup.cfg puts the executables where `ros2 run` looks (lib/pendulum3d_ros); link them
	@# into .venv/bin too so that they are on PATH once the environment is active.
	for exe in $(VENV)/lib/pendulum3d_ros/*; do ln -sf "../lib/pendulum3d_ros/$${exe##*/}" $(VENV)/bin/; done
	touch $(STAMP)

# .venv as the package's ament prefix, laid out as `colcon build --symlink-install` lays out
# install/ (setup.py's data_files, which an editable install leaves out): real folders and one
# link per file into this checkout, made by colcon's own `symlink_data` command, so that edits
# show up and `ros2 launch`'s os.walk (which follows no link to a folder) finds every file. The
# marker in the ament index and share/pendulum3d_ros let `ros2 run`, `ros2 launch` and
# `ros2 pkg` find the package (and lib/pendulum3d_ros, where setup.cfg puts the executables).
# The folders are prerequisites too: a file added to or removed from one remakes the prefix.
SHARED := config launch foxglove resource
COLCON_COMMANDS = $$($(PY) -c 'import colcon_core.task.python as m, os; \
  print(os.path.join(os.path.dirname(m.__file__), "colcon_distutils_commands"))')
$(AMENT): $(STAMP) Makefile setup.py package.xml $(SHARED) $(wildcard $(addsuffix /*,$(SHARED)))
	@# rm first: a `pip install .` leaves copies there, and an older prefix linked whole folders.
	rm -rf $(VENV)/share/pendulum3d_ros $(VENV)/share/ament_index/resource_index/packages/pendulum3d_ros
	PYTHONPATH=$(COLCON_COMMANDS) PYTHONWARNINGS=ignore \
	  $(PY) setup.py --quiet symlink_data --install-dir "$(abspath $(VENV))"
	@# The activate scripts set ROS_DISTRO as a sourced Jazzy setup.bash does (ros2 doctor).
	distro=$$($(PY) -c 'import pendulum3d_ros; print(pendulum3d_ros.ROS_DISTRO)') && \
	  cd $(VENV)/bin && sed -i '/# pendulum3d_ros$$/d' activate activate.fish activate.csh && \
	  echo "export ROS_DISTRO=$$distro  # pendulum3d_ros" >> activate && \
	  echo "set -gx ROS_DISTRO $$distro  # pendulum3d_ros" >> activate.fish && \
	  echo "setenv ROS_DISTRO $$distro  # pendulum3d_ros" >> activate.csh
	touch $(AMENT)

demo: $(STAMP) $(AMENT)
	$(VENV)/bin/pendulum3d demo

# Parallel test workers (pytest-xdist): the DDS tests mostly wait on their nodes, and each
# claims domains of its own (test/helpers/processes.py). TEST_WORKERS=0: one process.
TEST_WORKERS ?= 3
# Each worker takes the next two tests whenever it is free; the longest run first (test/conftest.py).
XDIST = -n $(TEST_WORKERS) --dist load --maxschedchunk 2

# Everything, as CI runs it; the slowest tests listed at the end.
test: $(STAMP) $(AMENT)
	$(PY) -m pytest -q $(XDIST) --durations=15 test

# The quick offline tier: everything but the dds/ folders and test/system (test/conftest.py
# marks them): test/core, bag, analysis, cli, ros (no node started) and test/lint.
check: $(STAMP) $(AMENT)
	$(PY) -m pytest -q $(XDIST) -m 'not dds and not system' test

# The linters alone: flake8 and pep257 as ament configures them, the import floors.
lint: $(STAMP)
	$(PY) -m pytest -q test/lint/test_flake8.py test/lint/test_pep257.py \
	  test/lint/test_import_contract.py

# The docs site (doc/), as rosdoc2 builds it with Sphinx; test/system/test_docs.py builds it -W.
docs: $(STAMP)
	$(PY) -m sphinx -W --keep-going -b html doc build/doc/html

# The generated reference pages (parameters, topics, command line), which
# test/cli/test_reference_pages.py checks.
reference: $(STAMP)
	$(PY) doc/reference_pages.py --write doc/reference

# The speed of the loop over DDS and of the batch engine (doc/performance.md lists the rest:
# each script runs as `$(PY) -m benchmarks.<job>.<script>`).
bench: $(STAMP)
	$(PY) -m benchmarks.speed.lockstep

bench-batch: $(STAMP)
	$(PY) -m benchmarks.speed.batch

clean:
	rm -rf $(VENV) build install log runs *.egg-info
