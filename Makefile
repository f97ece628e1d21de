# Two commands set everything up on a fresh machine (Python >= 3.11 with venv):
#   make reproduce   create .venv, install, run the main job on the default configuration
#   make analyses    the main job with the analyses beyond it (learning curve, ablation, families)
#   make test        create .venv with the dev extras, lint, run all tests
#   make docs        the documentation site in docs/_build/html (its tutorials run)
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: reproduce analyses test test-fast lint format bench kernels docs clean

# the robot side's kernels, built ahead of time (src/prcontact/compiled.py lists the sources)
KERNEL_SOURCES := $(addprefix src/prcontact/,compiled.py robot/buffers.py robot/parameters.py \
	robot/realtime.py control/reactions.py control/fusion_kernels.py control/kernels.py \
	monitor/kernels.py sim/kernels.py)

# uv installs in seconds what pip takes minutes for; pip installs uv itself
UV := $(BIN)/uv pip install --quiet --python $(BIN)/python

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(BIN)/uv: | $(BIN)/python
	$(BIN)/python -m pip install --quiet "uv>=0.9,<1"

$(VENV)/.installed: pyproject.toml | $(BIN)/uv
	$(UV) -e ".[all]"
	touch $@

$(VENV)/.installed-dev: pyproject.toml | $(BIN)/uv
	$(UV) -e ".[dev]"
	touch $@ $(VENV)/.installed

$(VENV)/.kernels: $(KERNEL_SOURCES) | $(VENV)/.installed
	PRCONTACT_JIT=1 $(BIN)/python -m prcontact.compiled
	touch $@

kernels: $(VENV)/.kernels

$(VENV)/.installed-docs: pyproject.toml | $(BIN)/uv
	$(UV) -e ".[all,docs]"
	touch $@ $(VENV)/.installed

# warnings are errors: a broken reference or docstring fails the build
docs: $(VENV)/.installed-docs $(VENV)/.kernels
	rm -rf docs/generated docs/auto_tutorials
	$(BIN)/sphinx-build -W --keep-going -q -b html docs docs/_build/html
	@echo "docs: docs/_build/html/index.html"

reproduce: $(VENV)/.installed $(VENV)/.kernels
	$(BIN)/prcontact reproduce

analyses: $(VENV)/.installed $(VENV)/.kernels
	$(BIN)/prcontact reproduce --analyses

# the tests in TEST_WORKERS processes, each file's in one (its fixtures built once), the
# tests of the quick reproduction in one and first, the longest (tests/conftest.py)
TEST_WORKERS ?= 2
PYTEST := $(BIN)/python -m pytest -n $(TEST_WORKERS) --dist loadgroup --no-loadscope-reorder

test: $(VENV)/.installed-dev $(VENV)/.kernels lint
	$(PYTEST)

test-fast: $(VENV)/.installed-dev $(VENV)/.kernels
	$(PYTEST) -m "not slow"

lint: $(VENV)/.installed-dev
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/lint-imports

format: $(VENV)/.installed-dev
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

# every benchmark (monitor.py needs the models of make reproduce; real_robot.py scores them
# where they are)
bench: $(VENV)/.installed $(VENV)/.kernels
	$(BIN)/python benchmarks/robot_model.py
	$(BIN)/python benchmarks/closed_loop.py
	$(BIN)/python benchmarks/campaign_scaling.py
	$(BIN)/python benchmarks/encoder_checks.py
	$(BIN)/python benchmarks/reactions.py
	$(BIN)/python benchmarks/monitor.py
	$(BIN)/python benchmarks/outcome_policy.py
	$(BIN)/python benchmarks/false_alarms.py
	$(BIN)/python benchmarks/real_robot.py

clean:
	rm -rf $(VENV) results .pytest_cache .ruff_cache .hypothesis src/prcontact/_kernels_* \
		docs/_build docs/generated docs/auto_tutorials
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
