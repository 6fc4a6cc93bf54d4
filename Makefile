# cerebra: the two commands a newcomer needs are `make install` and `make test`.
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip
STAMP := $(VENV)/.installed
EDITABLE := --config-settings editable_mode=compat
PACKAGES := -e services/common -e "services/sim[arm,so100]" -e "services/brain[full]" -e services/cerebellum -e services/gateway -e "cli[record]" -e testsupport
export MUJOCO_GL ?= egl

.PHONY: install test test-fast lint typecheck protos protos-check test-compose bench clean
install: $(STAMP)

$(STAMP): constraints.txt requirements-dev.txt $(wildcard services/*/pyproject.toml) cli/pyproject.toml testsupport/pyproject.toml scripts/install_system_deps.sh
	scripts/install_system_deps.sh
	@if [ ! -x $(PY) ]; then py312=$$(scripts/find_python.sh) && echo "creating $(VENV) with $$py312" && $$py312 -m venv $(VENV); fi
	$(PIP) install -q -U pip
	$(PIP) install -q -c constraints.txt -r requirements-dev.txt
	$(PIP) install -q -c constraints.txt $(EDITABLE) $(PACKAGES)
	# The arm sim: robosuite pins mink==0.0.5 (numpy < 2), which cannot resolve beside lerobot's numpy 2.2, and its
	# env code never imports mink; so robosuite goes in without its dependencies (those it uses come with cerebra-sim[arm]).
	$(PIP) install -q -c constraints.txt --no-deps robosuite
	touch $@

protos: install
	scripts/gen_protos.sh

protos-check:
	scripts/gen_protos.sh --check

lint:
	$(VENV)/bin/ruff check .
	$(PY) scripts/import_cycles.py

# mypy: strict on cerebra.common and the cerebellum's control/safety/actions, default elsewhere (pyproject.toml).
TYPED := services/common/src/cerebra services/sim/src/cerebra services/brain/src/cerebra services/cerebellum/src/cerebra \
	services/gateway/src/cerebra cli/src/cerebra testsupport/src/cerebra
typecheck:
	$(VENV)/bin/mypy $(TYPED)

# Every test that needs no Docker engine: every tier but compose (tiers: testsupport/src/cerebra/testsupport/tiers.py).
test: install protos-check lint typecheck
	$(VENV)/bin/pytest

# The unit tier: tests that start nothing (no process, no robosuite env, no torch model). Minutes, not tens.
test-fast: install
	$(VENV)/bin/pytest -m unit

test-compose: install
	$(VENV)/bin/pytest tests/compose --compose

bench: install
	$(VENV)/bin/cerebra bench all

clean:
	rm -rf $(VENV) .pytest_cache
