# Sheepdog: `make demo` runs the main job, `make test` the whole suite. Both install first.
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# Versions CI tested (pip freeze of a fresh '.[all]' install): `make lock` rewrites it.
# `pip -c` pins only the packages listed, so a dependency newer than the lock still installs.
LOCK := constraints.txt
LOCK_VENV := .lock-venv

.PHONY: install demo test lint typecheck pytest bench clean lock

install: $(STAMP)

$(STAMP): pyproject.toml $(LOCK)
	@test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c $(LOCK) -e '.[all]'
	@touch $(STAMP)

# Re-resolve '.[all]' in a throw-away venv and freeze it into the lock. Pins already in the
# lock are kept (-c) and new dependencies get the newest versions pyproject allows;
# `make lock UPGRADE=1` re-resolves everything from scratch.
lock:
	rm -rf $(LOCK_VENV)
	$(PY) -m venv $(LOCK_VENV)
	$(LOCK_VENV)/bin/python -m pip install --quiet --upgrade pip
	$(LOCK_VENV)/bin/python -m pip install --quiet $(if $(UPGRADE),,-c $(LOCK)) '.[all]'
	{ echo "# pip constraints: the versions of a fresh '.[all]' install. Rewrite: make lock"; \
	  $(LOCK_VENV)/bin/python -m pip freeze --exclude sheepdog; } > $(LOCK).new
	mv $(LOCK).new $(LOCK)
	rm -rf $(LOCK_VENV)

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
	rm -rf $(VENV) $(LOCK_VENV) out .pytest_cache .mypy_cache .ruff_cache
