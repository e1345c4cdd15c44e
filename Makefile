# The README's commands. Each target creates the virtualenv and installs what it needs.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

# Main job knobs: make train TIMESTEPS=1000000 ENV=AntBulletEnv-v0
ENV        ?= HalfCheetahBulletEnv-v0
TIMESTEPS  ?= 100000
SEED       ?= 0
OUT        ?= runs
# Docs builds here have no network: no intersphinx inventories (make docs DOCS_OFFLINE=0 with one).
DOCS_OFFLINE ?= 1

.PHONY: train test test-slow test-cluster test-docs test-packaging typecheck docs-strict lint docs bench install clean

$(STAMP): setup.cfg pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --upgrade pip
	# torch first, pinned to the CPU build on local disk (an unpinned resolution pulls CUDA).
	$(PY) -m pip install torch==2.13.0
	$(PY) -m pip install -e ".[extra,zoo,bench,export,tests,docs]"
	touch $(STAMP)

install: $(STAMP)

train: $(STAMP)
	$(PY) scripts/train_pfpn.py --env $(ENV) --timesteps $(TIMESTEPS) --seed $(SEED) --out $(OUT)

test: $(STAMP)
	$(PY) -m pytest -n 2 -q

test-slow: $(STAMP)
	$(PY) -m pytest -m slow -q

# The Ray engine's tests on a real local cluster (the [cluster] extra).
test-cluster: $(STAMP)
	$(PY) -m pip install -e ".[cluster]"
	$(PY) -m pytest -m cluster -q -p no:xdist

# Every code block of README.md, docs/ and zoo_hyperparams/README.md run verbatim (Sybil), the
# budgets cut at run time by environment variables (tests/docs_budget/sitecustomize.py).
test-docs: $(STAMP)
	$(PY) -m pytest -m docs_examples -q -p no:xdist

# What a pip user gets: sdist + wheel (python -m build, twine check), then one fresh venv per
# extra (torch==2.13.0 first) running that extra's documented commands at a cut budget.
test-packaging: $(STAMP)
	$(PY) -m pytest -m packaging -q -p no:xdist

# mypy under pyproject.toml's [tool.mypy] (not yet in .ci/run: files of other issues still move).
typecheck: $(STAMP)
	$(VENV)/bin/mypy sb3_pfpn

# The docs build with every cross-reference resolved (-n, intersphinx) and warnings as errors.
docs-strict: $(STAMP)
	SB3_PFPN_DOCS_OFFLINE=$(DOCS_OFFLINE) $(VENV)/bin/sphinx-build -n -W --keep-going -b html docs docs/_build/strict

lint: $(STAMP)
	$(VENV)/bin/ruff check sb3_pfpn tests scripts
	$(VENV)/bin/ruff format --check sb3_pfpn tests scripts
	# the import-layer contract of setup.cfg: the library never imports the lab
	$(VENV)/bin/lint-imports setup.cfg

docs: $(STAMP)
	SB3_PFPN_DOCS_OFFLINE=$(DOCS_OFFLINE) $(VENV)/bin/sphinx-build -W -b html docs docs/_build/html

bench: $(STAMP)
	$(PY) -m sb3_pfpn.experiments.cost throughput

clean:
	rm -rf $(VENV) docs/_build build dist *.egg-info
