# One set-up path for newcomers, CI and developers. Every target is idempotent: a second run
# finds its stamps up to date and does nothing slow.
#
#   make main     set up, render the default flights if missing, evaluate every algorithm
#   make test     set up (venv, ROS 2 wheels, message build) and run the whole test suite
#   make setup    only set up
#   make build    rebuild the package into install/ after a change
#   make test-quick    the edit-test loop: the tests that need neither ROS nor minutes (< 1 min)
#   make test-toolkit  the ROS-free tests in a venv of their own where only `pip install -e .`
#                      put the toolkit: no ROS wheels, no colcon build
#   make test-graph    the node, node-graph and container tests (CI runs them against Kilted too)
#
# ROS_DISTRO=kilted (with VENV, BUILD_BASE and INSTALL_BASE of its own) sets up the same package
# against the Kilted wheels. Versions are pinned by requirements/$(ROS_DISTRO)-constraints.txt;
# without that file the newest wheels are taken (then pin them with scripts/freeze_constraints).

ROS_DISTRO ?= jazzy
VENV ?= .venv
BUILD_BASE ?= build
INSTALL_BASE ?= install
PYTHON ?= python3

SHELL := /bin/bash
VENV_ABS := $(abspath $(VENV))
ROS_PREFIX_jazzy := ros-jazzy-
ROS_PREFIX_kilted := ros-
ROS_PREFIX := $(ROS_PREFIX_$(ROS_DISTRO))
ifeq ($(ROS_PREFIX),)
$(error ROS_DISTRO must be jazzy or kilted, not '$(ROS_DISTRO)')
endif
ROS_PACKAGE_LISTS := requirements/ros-packages.txt $(wildcard requirements/ros-packages-$(ROS_DISTRO).txt)
ROS_WHEELS := $(addprefix $(ROS_PREFIX),$(shell cat $(ROS_PACKAGE_LISTS) | grep -v '^\#'))
CONSTRAINTS := requirements/$(ROS_DISTRO)-constraints.txt
DEPS_STAMP := $(VENV)/.feature_localizer-deps
BUILD_STAMP := $(INSTALL_BASE)/.feature_localizer-built
PACKAGE_SOURCES := package.xml CMakeLists.txt setup.py requirements/python.txt \
	$(wildcard cmake/* env-hooks/* msg/* config/* launch/* bags/*.yaml) \
	$(shell find feature_localizer -name '*.py')
# The build sees the wheels' prefix as its ROS underlay.
BUILD_ENV := PATH="$(VENV_ABS)/bin:$$PATH" AMENT_PREFIX_PATH="$(VENV_ABS)" \
	CMAKE_PREFIX_PATH="$(VENV_ABS)" VIRTUAL_ENV="$(VENV_ABS)"

TOOLKIT_VENV ?= .venv-toolkit
TOOLKIT_STAMP := $(TOOLKIT_VENV)/.feature_localizer-toolkit
PIP_QUIET := --quiet --disable-pip-version-check $(if $(wildcard $(CONSTRAINTS)),--constraint $(CONSTRAINTS))

.PHONY: setup build test test-quick test-toolkit test-graph main clean

setup: $(BUILD_STAMP)

build: $(BUILD_STAMP)

test: $(BUILD_STAMP)
	VENV=$(VENV_ABS) scripts/with_env $(INSTALL_BASE) pytest

test-quick: $(BUILD_STAMP)
	VENV=$(VENV_ABS) scripts/with_env $(INSTALL_BASE) pytest -q -m 'not ros and not slow'

test-graph: $(BUILD_STAMP)
	VENV=$(VENV_ABS) scripts/with_env $(INSTALL_BASE) pytest -q test/test_nodes.py \
		test/test_node_graph.py test/test_flight_nodes.py test/test_node_container.py

test-toolkit: $(TOOLKIT_STAMP)
	PATH="$(abspath $(TOOLKIT_VENV))/bin:$$PATH" $(TOOLKIT_VENV)/bin/pytest -q -m 'not ros'

$(TOOLKIT_STAMP): setup.py requirements/python.txt requirements/test.txt $(wildcard $(CONSTRAINTS))
	test -x $(TOOLKIT_VENV)/bin/python || $(PYTHON) -m venv $(TOOLKIT_VENV)
	$(TOOLKIT_VENV)/bin/python -m pip install $(PIP_QUIET) --requirement requirements/test.txt \
		setuptools wheel
	$(TOOLKIT_VENV)/bin/python -m pip install $(PIP_QUIET) --no-build-isolation --editable .
	touch $@

main: $(BUILD_STAMP)
	VENV=$(VENV_ABS) scripts/with_env $(INSTALL_BASE) feature-localizer main

$(DEPS_STAMP): $(ROS_PACKAGE_LISTS) requirements/python.txt requirements/build.txt \
		requirements/test.txt \
		$(wildcard $(CONSTRAINTS))
	test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --disable-pip-version-check \
		$(if $(wildcard $(CONSTRAINTS)),--constraint $(CONSTRAINTS)) \
		--requirement requirements/python.txt --requirement requirements/build.txt \
		--requirement requirements/test.txt $(ROS_WHEELS)
	touch $(VENV)/COLCON_IGNORE $@

$(BUILD_STAMP): $(DEPS_STAMP) $(PACKAGE_SOURCES)
	$(BUILD_ENV) $(VENV)/bin/colcon --log-base $(BUILD_BASE)/log build --paths . \
		--build-base $(BUILD_BASE) --install-base $(INSTALL_BASE) \
		--event-handlers console_cohesion- status- summary+ \
		--cmake-args -DPython3_EXECUTABLE=$(VENV_ABS)/bin/python -DBUILD_TESTING=OFF
	scripts/link_install_space $(VENV) $(INSTALL_BASE)
	touch $@

clean:
	rm -rf $(BUILD_BASE) $(INSTALL_BASE)
