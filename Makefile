# make setup | run | test | bench | install-check | browser-deps.
# setup, run, test and bench set up .venv first when needed; install-check
# makes a venv of its own; browser-deps installs Chromium for the tests.
VENV := .venv
STAMP := $(VENV)/.installed
PYTEST_ARGS ?=
# pytest-xdist workers for `make test` (the suite takes about 10 min on one core, 5-6 on two).
PYTEST_WORKERS ?= 2
# BROWSER_DEPS=0 makes browser-deps (and so `make test`) install nothing.
BROWSER_DEPS ?= 1

.PHONY: setup run test bench install-check browser-deps

setup: $(STAMP)

# Create the venv with a Python 3.12 from scripts/find_python.sh (honours
# $$PYTHON), then install the package editable with its test extra, and
# compile the simulation kernels into numba's cache (drake-flexloop compile, with
# the loops compiled for the own-law example and the test laws' scenarios,
# a minute or two once), so that no run pays for it. The stamp makes this
# rerun only when pyproject.toml changes.
$(STAMP): pyproject.toml
	@if [ ! -x $(VENV)/bin/python ]; then \
	    py=$$(bash scripts/find_python.sh) || exit 1; \
	    echo "creating $(VENV) with $$py"; \
	    "$$py" -m venv $(VENV) || exit 1; \
	fi
	$(VENV)/bin/python -m pip install -e '.[test]'
	$(VENV)/bin/drake-flexloop compile examples/own_law/joint_pd.yaml tests/experiments/laws/ok.yaml tests/experiments/laws/integral_pd.yaml
	touch $@

# The main job: the paper's x-translation (C1 = 0.5) with its figures, then
# the modal analysis (Table 3, Figs. 4-7).
run: $(STAMP)
	$(VENV)/bin/drake-flexloop simulate x_translation_c050 --out build/x_translation_c050
	$(VENV)/bin/drake-flexloop modes --out build/modes

# The tests install nothing: browser-deps brings the browser that
# tests/plots/test_browser.py needs (which skips, saying why, without one).
test: browser-deps $(STAMP)
	$(VENV)/bin/python -m pytest -n $(PYTEST_WORKERS) $(PYTEST_ARGS)

# Debian's chromium for tests/plots/test_browser.py: installed with apt-get
# when no chromium is on PATH (and DRAKE_FLEXLOOP_BROWSER names no executable).
# As root with apt-get (CI) a failed install stops the build; otherwise it
# says how to install it and goes on, and the browser test skips.
browser-deps:
	@if command -v chromium >/dev/null 2>&1; then \
	    echo "browser-deps: chromium is $$(command -v chromium)"; \
	elif [ -n "$${DRAKE_FLEXLOOP_BROWSER:-}" ] && command -v "$$DRAKE_FLEXLOOP_BROWSER" >/dev/null 2>&1; then \
	    echo "browser-deps: using DRAKE_FLEXLOOP_BROWSER=$$DRAKE_FLEXLOOP_BROWSER"; \
	elif [ "$(BROWSER_DEPS)" = 0 ]; then \
	    echo "browser-deps: no chromium on PATH; BROWSER_DEPS=0, so not installing it (the browser test will skip)"; \
	elif [ "$$(id -u)" != 0 ] || ! command -v apt-get >/dev/null 2>&1; then \
	    echo "browser-deps: no chromium on PATH, and installing it needs root and apt-get:"; \
	    echo "browser-deps:   sudo apt-get install chromium  (or set DRAKE_FLEXLOOP_BROWSER=/path/to/chrome);"; \
	    echo "browser-deps: going on without it (the browser test will skip)"; \
	else \
	    echo "browser-deps: no chromium on PATH; installing Debian's chromium: apt-get update && apt-get install -y chromium"; \
	    export DEBIAN_FRONTEND=noninteractive; \
	    apt-get update -q && apt-get -q -o DPkg::Lock::Timeout=600 install -y chromium || exit 1; \
	    command -v chromium >/dev/null 2>&1 || { echo "browser-deps: chromium still not on PATH after the install"; exit 1; }; \
	    echo "browser-deps: installed $$(command -v chromium)"; \
	fi

bench: $(STAMP)
	$(VENV)/bin/python benchmarks/run_all.py

# What a user gets from `pip install .`: builds the wheel, installs it (not
# editable) into a fresh venv in a temporary directory, and runs
# `drake-flexloop modes` and `simulate x_translation_c050` from outside the
# checkout (scripts/install_check.sh says what it checks). Needs PyPI.
install-check:
	bash scripts/install_check.sh
