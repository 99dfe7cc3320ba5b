# One set-up path for newcomers, CI and developers. Every target is idempotent: a second run
# finds its stamps up to date and does nothing slow.
#
#   make main     set up, render the default flights if missing, evaluate every algorithm
#   make test     set up (venv, ROS 2 wheels, message build) and run the whole test suite
#   make setup    only set up
#   make build    rebuild the package into install/ after a change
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
PACKAGE_SOURCES := package.xml CMakeLists.txt $(wildcard cmake/* msg/* config/* launch/* bags/*.yaml) \
	$(shell find feature_localizer -name '*.py')
# The build sees the wheels' prefix as its ROS underlay.
BUILD_ENV := PATH="$(VENV_ABS)/bin:$$PATH" AMENT_PREFIX_PATH="$(VENV_ABS)" \
	CMAKE_PREFIX_PATH="$(VENV_ABS)" VIRTUAL_ENV="$(VENV_ABS)"

.PHONY: setup build test main clean

setup: $(BUILD_STAMP)

build: $(BUILD_STAMP)

test: $(BUILD_STAMP)
	VENV=$(VENV_ABS) scripts/with_env $(INSTALL_BASE) pytest

main: $(BUILD_STAMP)
	VENV=$(VENV_ABS) scripts/with_env $(INSTALL_BASE) python -m feature_localizer.evaluation.main_job

$(DEPS_STAMP): $(ROS_PACKAGE_LISTS) requirements/python.txt requirements/test.txt \
		$(wildcard $(CONSTRAINTS))
	test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --disable-pip-version-check \
		$(if $(wildcard $(CONSTRAINTS)),--constraint $(CONSTRAINTS)) \
		--requirement requirements/python.txt \
		--requirement requirements/test.txt $(ROS_WHEELS)
	touch $(VENV)/COLCON_IGNORE $@

$(BUILD_STAMP): $(DEPS_STAMP) $(PACKAGE_SOURCES)
	$(BUILD_ENV) $(VENV)/bin/colcon --log-base $(BUILD_BASE)/log build --paths . \
		--build-base $(BUILD_BASE) --install-base $(INSTALL_BASE) --symlink-install \
		--event-handlers console_cohesion- status- summary+ \
		--cmake-args -DPython3_EXECUTABLE=$(VENV_ABS)/bin/python -DBUILD_TESTING=OFF
	scripts/link_install_space $(VENV) $(INSTALL_BASE)
	touch $@

clean:
	rm -rf $(BUILD_BASE) $(INSTALL_BASE)
