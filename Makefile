# Sheepdog: `make demo` runs the main job, `make test` the whole suite. Both install first.
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install demo test lint typecheck pytest bench clean

install: $(STAMP)

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[all]'
	@touch $(STAMP)

demo: install
	$(BIN)/sheepdog demo --out out/demo

lint: install
	$(BIN)/ruff check planner twin service clients sheepdog tests benchmarks
	$(BIN)/ruff format --check planner twin service clients sheepdog tests benchmarks

typecheck: install
	$(BIN)/mypy planner service twin clients sheepdog

pytest: install
	$(BIN)/python -m pytest -q

test: lint typecheck pytest

bench: install
	@for b in benchmarks/bench_*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

clean:
	rm -rf $(VENV) out .pytest_cache .mypy_cache .ruff_cache
