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

.PHONY: train test test-slow test-cluster lint docs bench install clean

$(STAMP): setup.cfg pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --upgrade pip
	# torch first, pinned to the CPU build on local disk (an unpinned resolution pulls CUDA).
	$(PY) -m pip install torch==2.13.0
	$(PY) -m pip install -e ".[extra,zoo,bench,tests,docs]"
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

lint: $(STAMP)
	$(VENV)/bin/ruff check sb3_pfpn tests scripts
	$(VENV)/bin/ruff format --check sb3_pfpn tests scripts

docs: $(STAMP)
	$(VENV)/bin/sphinx-build -W -b html docs docs/_build/html

bench: $(STAMP)
	$(PY) scripts/bench_throughput.py

clean:
	rm -rf $(VENV) docs/_build build dist *.egg-info
