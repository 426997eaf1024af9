# The two commands of the README: `make demo` and `make test`.
# Both create the virtual environment .venv when it is missing, from pyproject.toml.
# `make locked` builds .venv from requirements.lock instead: the exact versions (with hashes)
# that produced results/; `make test-locked` runs the suite in such an environment (.venv-locked).
PYTHON ?= $(shell command -v python3.13 2>/dev/null || command -v python3)
VENV := .venv
STAMP := $(VENV)/.installed
LOCKED := .venv-locked
CHECK_PY = @$(1)/bin/python -c 'import sys; assert sys.version_info[:2] == (3, 13), "jdr needs Python 3.13 (bpy 5.3 wheels), got " + sys.version'

.PHONY: demo test lint docs results venv locked test-locked clean

venv: $(STAMP)

$(STAMP): pyproject.toml
	@test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(call CHECK_PY,$(VENV))
	$(VENV)/bin/python -m pip install --quiet --upgrade pip
	$(VENV)/bin/python -m pip install --quiet -e '.[test]'
	@touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/python -m benchmark.demo

# The suite in TEST_WORKERS processes (pytest-xdist; a module's tests stay in one process, so its fixtures are
# made once, and the cores are shared among the processes; the longest modules go first, in the order
# tests/conftest.py::LONGEST_FIRST gives, not by their number of tests); 0 runs it in this process. Two processes take
# about 6.5 min on 2 cores (15-16 in one).
TEST_WORKERS ?= 2
PYTEST_ARGS = $(if $(filter 0,$(TEST_WORKERS)),,-n $(TEST_WORKERS) --dist loadscope --no-loadscope-reorder)

test: $(STAMP)
	$(VENV)/bin/python -m pytest $(PYTEST_ARGS)

# The linter (ruff: pyflakes, import order, bugbear, pydocstyle's numpy convention; pyproject.toml's
# [tool.ruff]) over the whole tree. A .venv made by `make locked` gets the pinned ruff of the lint extra.
lint: $(STAMP)
	@$(VENV)/bin/python -m ruff --version >/dev/null 2>&1 || $(VENV)/bin/python -m pip install --quiet -e '.[lint]'
	$(VENV)/bin/python -m ruff check .

# Every committed result, regenerated at the current version (hours on 2 cores; resumable, step by step):
# `make results` prints the plan and its time estimate, then runs what is left; `make results ONLY=default`
# runs one step (and the datasets it needs); `make results ONLY=default REDO=1` runs it again from
# nothing even where done (a clone's RELEASE.json says done); `make results PLAN=1` only prints the plan. Writes
# results/RELEASE.md (python -m benchmark.release --help).
results: $(STAMP)
	$(VENV)/bin/python -m benchmark.release $(if $(ONLY),--only $(ONLY)) $(if $(PLAN),--plan) $(if $(REDO),--redo) $(RESULTS_ARGS)

# The documentation: the tutorials and the quick start run as written (each in an empty folder),
# then Sphinx with warnings as errors (the gallery's scripts run on tiny renders), then an offline
# check of every local link, then the front page in headless Chromium. HTML in docs/_build/html.
docs: $(STAMP)
	$(VENV)/bin/python docs/run_blocks.py docs/quickstart.md docs/tutorials/*.md
	$(VENV)/bin/python -m sphinx -W --keep-going -b html -q docs docs/_build/html
	$(VENV)/bin/python docs/check_links.py docs/_build/html
	$(VENV)/bin/python docs/check_browser.py docs/_build/html/index.html docs/_build/html/auto_examples/index.html \
		docs/_build/html/api/jdr.html

# The locked environment: every package at the version of requirements.lock, checked by hash.
locked:
	@test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(call CHECK_PY,$(VENV))
	$(VENV)/bin/python -m pip install --quiet --require-hashes -r requirements.lock
	$(VENV)/bin/python -m pip install --quiet --no-deps -e .
	$(VENV)/bin/python -m pip check
	@touch $(STAMP)

test-locked:
	@test -x $(LOCKED)/bin/python || $(PYTHON) -m venv $(LOCKED)
	$(call CHECK_PY,$(LOCKED))
	$(LOCKED)/bin/python -m pip install --quiet --require-hashes -r requirements.lock
	$(LOCKED)/bin/python -m pip install --quiet --no-deps -e .
	$(LOCKED)/bin/python -m pip check
	$(LOCKED)/bin/python -m pytest -q $(PYTEST_ARGS)

clean:
	rm -rf $(VENV) $(LOCKED) .pytest_cache docs/_build docs/auto_examples docs/api/generated
