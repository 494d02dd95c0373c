# One-command set-up: `make run` runs the mission, `make test` runs the checks and tests.
# Both install what they need first: Debian packages for headless rendering and graphviz
# (when run as root on Debian/Ubuntu), then a virtual environment in .venv.
SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
SYSTEM_PACKAGES := libegl1 libegl-mesa0 libopengl0 libgl1-mesa-dri libosmesa6 libgomp1 graphviz
OUT ?= out/run
SEED ?= 0
JOBS ?= 2

.PHONY: setup system-deps bytecode run sim-check test lint format clean

PACKAGES := core pepper_task behaviours perception servo sim trees

setup: system-deps $(VENV)/.installed bytecode

# The project's modules compiled once, not at every start: an editable install leaves them
# as sources, and with PYTHONDONTWRITEBYTECODE set (as in CI images) each run compiled them
# again (~0.45 s of a mission's start, issue #17). compileall skips what is up to date.
bytecode: $(VENV)/.installed
	$(BIN)/python -m compileall -q $(PACKAGES)

system-deps:
	@missing=$$(for p in $(SYSTEM_PACKAGES); do \
	    dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q 'install ok installed' || echo $$p; done | tr '\n' ' '); \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo "installing system packages: $$missing"; \
	    DEBIAN_FRONTEND=noninteractive apt-get update -qq && \
	    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $$missing >/dev/null; \
	  else \
	    echo "missing system packages (install them as root): $$missing" >&2; exit 1; \
	  fi; \
	fi

$(VENV)/.installed: pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev]'
	touch $@

run: setup
	$(BIN)/pepper-task run --seed $(SEED) --out $(OUT) --overwrite

sim-check: setup
	$(BIN)/pepper-task sim-check --out out/sim-check --overwrite

lint: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/lint-imports

test: lint
	$(BIN)/python -m pytest -n $(JOBS) --durations=15
	$(BIN)/python -m pytest -m ray --durations=5  # a Ray driver, in a process of its own
	$(BIN)/python -m pytest -m qi --durations=5  # libqi, in a process of its own

format: setup
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

clean:
	rm -rf $(VENV) out .pytest_cache .ruff_cache *.egg-info
	find $(PACKAGES) tests -name __pycache__ -type d -prune -exec rm -rf {} +
