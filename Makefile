# Every target sets up .venv first: torch==2.13.0 (a CPU build on this machine) is installed before anything
# that depends on torch, so pip never pulls a multi-GB CUDA build.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
SOURCES := sb3_bdqn tests benchmarks examples train.py enjoy.py record_video.py

.PHONY: setup demo test lint format check-codestyle type docs benchmark-overhead clean

setup: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q torch==2.13.0
	$(BIN)/python -m pip install -q -e ".[atari,minatar,zoo,benchmark,ray,test,docs]"
	touch $@

# The main job: train BDQN and SB3's DQN on CartPole-v1 (same seed, same budget: the preset's 1e5 steps) with
# progress bars, then print both evaluations (deterministic, on a seeded evaluation env: reruns print the same returns).
demo: setup
	OMP_NUM_THREADS=1 $(BIN)/python examples/compare_dqn.py

# The default test run (what CI runs).
test: setup
	OMP_NUM_THREADS=1 $(BIN)/python -m pytest -n 2 --durations=10

lint: setup
	$(BIN)/ruff check $(SOURCES)

format: setup
	$(BIN)/ruff format $(SOURCES)
	$(BIN)/ruff check --fix $(SOURCES)

check-codestyle: setup
	$(BIN)/ruff format --check $(SOURCES)
	$(BIN)/ruff check $(SOURCES)

type: setup
	$(BIN)/mypy

# The documentation site (Sphinx, warnings are errors): docs/_build/html/index.html
docs: setup
	$(BIN)/sphinx-build -W --keep-going -b html docs docs/_build/html

benchmark-overhead: setup
	$(BIN)/python benchmarks/overhead.py

clean:
	rm -rf $(VENV) build dist *.egg-info .pytest_cache .mypy_cache .ruff_cache docs/_build
