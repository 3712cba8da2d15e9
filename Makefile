# The two commands: `make demo` runs the main job, `make test` runs the tests.
# Both create .venv and install the project into it on first use.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test nightly nightly-short bench clean

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e ".[test,service,ray,gpu-window]"
	touch $(STAMP)

demo: $(STAMP)
	scripts/ensure_system_packages.sh --render-only
	$(BIN)/comet-hil demo --out runs/demo

test: $(STAMP)
	scripts/ensure_system_packages.sh
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q -p no:cacheprovider

nightly: $(STAMP)
	$(BIN)/comet-hil campaign campaigns/nightly.yaml --out runs/nightly --record-history

nightly-short: $(STAMP)
	$(BIN)/comet-hil campaign campaigns/nightly.yaml --seeds 1 --out runs/ci-artifacts/nightly \
		--record-history

bench: $(STAMP)
	for b in benchmarks/*.py; do $(BIN)/python $$b || exit 1; done

clean:
	rm -rf $(VENV) runs .pytest_cache
