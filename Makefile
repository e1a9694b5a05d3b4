# Every target creates its own environment in .venv on first use (python3 -m venv + pip).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
JOBS ?= $(shell nproc 2>/dev/null || echo 2)
OUT ?= outputs

.PHONY: env test reproduce bench plot clean

env: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[test]"
	touch $(STAMP)

test: $(STAMP)
	$(BIN)/python -m pytest -q

reproduce: $(STAMP)
	$(BIN)/python scripts/reproduce.py --out $(OUT) --jobs $(JOBS)

bench: $(STAMP)
	$(BIN)/python scripts/bench.py $(BENCH_ARGS)

plot: $(STAMP)
	$(BIN)/kt-plot $(OUT)/runs --out $(OUT)

clean:
	rm -rf $(VENV) build *.egg-info
