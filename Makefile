# Every target sets up .venv first: torch==2.13.0 (a CPU build on this machine) is installed before anything
# that depends on torch, so pip never pulls a multi-GB CUDA build.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
SOURCES := sb3_bdqn tests benchmarks examples docs/conf.py docs/_ext train.py enjoy.py record_video.py

.PHONY: setup demo test test-numerics test-sb3-compat lint format check-codestyle type docs benchmark-overhead clean

setup: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q torch==2.13.0
	$(BIN)/python -m pip install -q -e ".[atari,minatar,zoo,benchmark,ray,test,docs]"
	touch $@

# The main job: train BDQN and SB3's DQN on CartPole-v1 (seeds 0, 1, 2, same budget: the preset's 1e5 steps) with
# progress bars, then print each run's evaluation and, per algorithm, the median and range over the seeds.
demo: setup
	OMP_NUM_THREADS=1 $(BIN)/python examples/compare_dqn.py

# The default test run (what CI runs).
test: setup
	OMP_NUM_THREADS=1 $(BIN)/python -m pytest -n 2 --durations=10

# The numerical tests again under other CPU kernels than the ones torch picks for this CPU (`make test` runs those):
# torch's portable kernels with MKL's compatible code path, then the AVX2 kernels where the CPU has them. Their
# tolerances are rounding-error bounds (tests/precision.py), so they hold whatever kernels run them.
NUMERICAL_TESTS := tests/test_blr.py tests/test_numerics.py tests/test_legacy_models.py tests/test_train_and_targets.py \
	tests/test_su.py::test_posterior_matches_numpy_closed_form tests/test_su.py::test_posterior_decay_weights_observations_by_age \
	tests/test_su.py::test_q_std_matches_numpy tests/test_bdqn.py::test_posterior_update_follows_equation_5_and_9
test-numerics: setup
	for kernels in "ATEN_CPU_CAPABILITY=default MKL_CBWR=COMPATIBLE" "ATEN_CPU_CAPABILITY=avx2"; do \
		if [ "$$kernels" = "ATEN_CPU_CAPABILITY=avx2" ] && ! grep -qw avx2 /proc/cpuinfo 2>/dev/null; then continue; fi; \
		env $$kernels $(BIN)/python -c "import os, torch; c = torch.backends.cpu.get_cpu_capability(); \
			assert c == os.environ['ATEN_CPU_CAPABILITY'].upper(), c; print('$$kernels: torch kernels', c)" || exit 1; \
		env $$kernels OMP_NUM_THREADS=1 $(BIN)/python -m pytest -n 2 -q -p no:cacheprovider $(NUMERICAL_TESTS) || exit 1; \
	done

# Stable-Baselines3's own DQN tests (from the source distribution of the installed SB3 version, downloaded once)
# with BDQN and with SU in DQN's place; the expected failures and their reasons: tests/sb3_compat/sb3_compat_plugin.py
test-sb3-compat: setup
	OMP_NUM_THREADS=1 $(BIN)/python tests/sb3_compat/run.py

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
