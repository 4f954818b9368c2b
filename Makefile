# mc_ros developer entry points.  See README.md and CONTRIBUTING.md.
#
#   make venv       create .venv (python3 -m venv) with requirements.txt + requirements-dev.txt
#                   + this package (editable)
#   make run        run the main job ($(RUN_CMD): sim_node) on its built-in defaults; Ctrl-C stops it
#   make test       run the whole test suite (what CI runs)
#   make test-fast  the quick subset for development: no ROS processes, nothing slow
#   make lint       ruff check, ruff format --check, mypy (the whole tree)
#
# The venv is rebuilt only when requirements.txt, requirements-dev.txt, setup.py, setup.cfg or
# package.xml change (stamp file .venv/.mc_ros.stamp), so every target is fast once it exists.

PYTHON  ?= python3
VENV    := .venv
VPY     := $(VENV)/bin/python
STAMP   := $(VENV)/.mc_ros.stamp
PIP     := $(VPY) -m pip --disable-pip-version-check
REQS    := requirements.txt requirements-dev.txt

# The main job: the node on its built-in default (stochastic model, config/stochastic_cycles.yaml).
# Other entry points: make run RUN_CMD=.venv/bin/mc_stability
RUN_CMD ?= $(VENV)/bin/sim_node
ARGS    ?=

# Loopback only: never let DDS discovery leave this machine.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST

.PHONY: all venv run test test-fast lint clean distclean

all: test

venv: $(STAMP)

# The package goes in editable (`pip install -e .`): edits under mc_ros/ take
# effect without reinstalling.  --use-pep517 makes it a PEP 660 editable
# install, whose console scripts land in .venv/bin (a legacy `setup.py develop`
# would honour setup.cfg and put them in .venv/lib/mc_ros).  An editable
# install copies no data_files: nothing lands in .venv/share/mc_ros, so code
# finds the config/ presets in the source tree (see README.md).
$(STAMP): $(REQS) setup.py setup.cfg package.xml
	test -x $(VPY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install -q $(addprefix -r ,$(REQS))
	$(PIP) install -q --no-deps --use-pep517 -e .
	touch $@

run: $(STAMP)
	ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST $(RUN_CMD) $(ARGS)

test: $(STAMP)
	ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST $(VPY) -m pytest -q test

# Markers `ros` and `slow` are set in each test file (CONTRIBUTING.md).
test-fast: $(STAMP)
	ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST $(VPY) -m pytest -q -m "not ros and not slow" test

# Every check runs even if an earlier one fails; the target fails if any did.
lint: $(STAMP)
	@rc=0; \
	echo "ruff check"; $(VENV)/bin/ruff check . || rc=1; \
	echo "ruff format --check"; $(VENV)/bin/ruff format --check . || rc=1; \
	echo "mypy (mypy.ini)"; $(VENV)/bin/mypy || rc=1; \
	exit $$rc

# colcon build products
clean:
	rm -rf build install log .pytest_cache .mypy_cache .ruff_cache

distclean: clean
	rm -rf $(VENV) .hypothesis *.egg-info
