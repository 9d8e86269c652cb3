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

# The main job: the paper's x-translation (C1 = 0.5) with its figures, then
# the modal analysis (Table 3, Figs. 4-7).
run: $(STAMP)
	$(VENV)/bin/drake-flexloop simulate x_translation_c050 --out build/x_translation_c050
	$(VENV)/bin/drake-flexloop modes --out build/modes

test: $(STAMP)
	$(VENV)/bin/python -m pytest $(PYTEST_ARGS)

bench: $(STAMP)
	$(VENV)/bin/python benchmarks/run_all.py
