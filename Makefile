# make setup | run | test | bench. Each target sets up .venv first when needed.
VENV := .venv
STAMP := $(VENV)/.installed
PYTEST_ARGS ?=

.PHONY: setup run test bench

setup: $(STAMP)

# Create the venv with a Python 3.12 from scripts/find_python.sh (honours
# $$PYTHON), then install the package editable with its test extra. The stamp
# makes this rerun only when pyproject.toml changes.
$(STAMP): pyproject.toml
	@if [ ! -x $(VENV)/bin/python ]; then \
	    py=$$(bash scripts/find_python.sh) || exit 1; \
	    echo "creating $(VENV) with $$py"; \
	    "$$py" -m venv $(VENV) || exit 1; \
	fi
	$(VENV)/bin/python -m pip install -e '.[test]'
	touch $@

run: $(STAMP)
	$(VENV)/bin/drake-flexloop modes --out build/modes

test: $(STAMP)
	$(VENV)/bin/python -m pytest $(PYTEST_ARGS)

bench: $(STAMP)
	$(VENV)/bin/python benchmarks/run_all.py
