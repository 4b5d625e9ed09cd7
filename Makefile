# Set-up and the project's two entry points. Only Python >= 3.11 and make are needed.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# The documentation site, and the screenshots its browser test takes of it.
SITE := build/site
SCREENSHOTS := build/screenshots
# Writes the notebooks, executed with their outputs, as .ipynb into the folder it is given.
NOTEBOOKS_BUILD := notebooks/build.py

.PHONY: demo test lint typecheck docs bench clean

$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c constraints.txt -e '.[test,docs]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/iltl demo --seed 0

# The docstring examples run as doctests; the site is built (warnings are errors) before the
# suite, whose browser test (tests/test_docs_site.py) then opens that site in Chromium.
test: $(STAMP)
	$(BIN)/ruff check toolkit automata verification tests benchmarks notebooks
	$(BIN)/mypy
	$(BIN)/python -m pytest -q --doctest-modules toolkit automata verification
	$(MAKE) --no-print-directory docs
	ILTL_DOCS_SITE=$(SITE) ILTL_DOCS_SCREENSHOTS=$(SCREENSHOTS) $(BIN)/python -m pytest -q

# The documentation site in build/site: the executed notebooks (docs/notebooks/, generated),
# then MkDocs with Material, the API reference from the docstrings; warnings are errors.
docs: $(STAMP)
	rm -rf docs/notebooks
	$(BIN)/python $(NOTEBOOKS_BUILD) docs/notebooks
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --site-dir $(SITE)

lint: $(STAMP)
	$(BIN)/ruff check toolkit automata verification tests benchmarks notebooks

typecheck: $(STAMP)
	$(BIN)/mypy

bench: $(STAMP)
	$(BIN)/python benchmarks/parse_models.py

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .mypy_cache .ruff_cache
