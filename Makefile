# Two user commands: `make demo` and `make test`. Both create .venv and
# install spinaxis (editable, with its test extras) when that is missing or
# pyproject.toml has changed since. `make docs` builds the documentation.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/spinaxis-install.stamp
DOCS_STAMP := $(VENV)/spinaxis-docs.stamp

.PHONY: demo test lint format bench docs clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -e '.[test]'
	touch $@

$(DOCS_STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -e '.[docs]'
	touch $@

demo: $(STAMP)
	$(BIN)/spinaxis demo --out demo_output

# The linter and the formatter check first, so a lint error fails CI; then
# pytest's own exit status decides: failures (1) and "no tests collected" (5)
# are both errors. The tests run on every core (pytest-xdist); tests that
# share an expensive fixture carry one xdist_group, so --dist loadgroup
# keeps them on one worker and the fixture is built once. The 15 slowest
# are listed, so the next slow test is seen when it arrives.
test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/python -m pytest -q -n auto --dist loadgroup --durations=15

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

format: $(STAMP)
	$(BIN)/ruff check --fix .
	$(BIN)/ruff format .

bench: $(STAMP)
	@set -e; found=0; \
	for script in benchmarks/bench_*.py; do \
		[ -e "$$script" ] || continue; \
		found=1; \
		echo "== $$script"; \
		$(BIN)/python "$$script"; \
	done; \
	if [ $$found -eq 0 ]; then echo "make bench: no benchmarks/bench_*.py found" >&2; exit 1; fi

# The site, with the notebooks executed, into docs/_build/html; any Sphinx
# warning fails it. -E reads every page again (a page left out of an
# incremental build would not repeat its warnings). Then linkcheck, offline:
# conf.py leaves every external address alone, so only the internal links
# (pages, anchors, files) are checked.
docs: $(DOCS_STAMP)
	$(BIN)/sphinx-build -b html -E -W --keep-going -d docs/_build/doctrees docs docs/_build/html
	$(BIN)/sphinx-build -b linkcheck -W --keep-going -q -d docs/_build/doctrees docs docs/_build/linkcheck

clean:
	rm -rf build dist demo_output .pytest_cache .hypothesis src/*.egg-info docs/_build docs/api/generated
