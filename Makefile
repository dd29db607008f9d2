# Two commands are the contract: `make run` (main job) and `make test` (ruff + pytest).
# Both build whatever is missing first: the venv from requirements.txt, then `colcon build`.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
STAMP := $(VENV)/.requirements-installed
SOURCES := $(shell find src -type f \( -name '*.py' -o -name '*.xml' -o -name '*.cfg' -o -name '*.yaml' \) 2>/dev/null) $(wildcard src/*/resource/*)
ENV := source ./setup.sh &&

.PHONY: build run test lint bench clean

build: install/.built

$(STAMP): requirements.txt
	@test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	@echo "installing pinned requirements into $(VENV) (first time: ~1 min)"
	@$(VENV)/bin/python -m pip install --quiet --disable-pip-version-check -r requirements.txt 2>&1 | grep -v 'is ignored: it is neither' || true
	@$(VENV)/bin/python -c "import rclpy, numba, control, mcap_ros2" || { echo "venv install failed"; exit 1; }
	@touch $@

install/.built: $(STAMP) $(SOURCES)
	@$(ENV) colcon --log-base log/colcon build --symlink-install --event-handlers console_cohesion- summary- > log/colcon-build.log 2>&1 \
		|| { cat log/colcon-build.log; exit 1; }
	@touch $@

run: build
	@$(ENV) lcsim run --scenario paper --duration 200 --record bags/paper-$$(date +%Y%m%d-%H%M%S)

test: build
	@$(ENV) ruff check src test
	@$(ENV) python -m pytest -q test

bench: build
	@$(ENV) lcsim bench

clean:
	rm -rf build install log .cache
