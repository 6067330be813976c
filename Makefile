# The two commands of the README: `make demo` and `make test`.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-all bench docs clean

# Small dense kernels run faster single-threaded on a shared machine; override with OPENBLAS_NUM_THREADS=...
export OPENBLAS_NUM_THREADS ?= 1

$(BIN)/python:
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "make: $(PYTHON) not found; install Python 3.11 or run 'make PYTHON=/path/to/python3.11'"; exit 1; }
	$(PYTHON) -m venv $(VENV)

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet --upgrade pip==26.3
	$(BIN)/python -m pip install --quiet -e ".[all,test,docs]"
	@touch $(STAMP)

demo: $(STAMP)
	$(BIN)/plantwise demo --output demo-output

test: $(STAMP)
	$(BIN)/python -m pytest -m "not slow"

test-all: $(STAMP)
	$(BIN)/python -m pytest

bench: $(STAMP)
	$(BIN)/python benchmarks/simulate.py --quick
	$(BIN)/python benchmarks/plant_assembly.py --quick
	$(BIN)/python benchmarks/propagate.py --quick
	$(BIN)/python benchmarks/greybox.py --quick
	$(BIN)/python benchmarks/workflow.py --quick

docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --quiet

clean:
	rm -rf $(VENV) demo-output .pytest_cache
