"""
Pytest plugin: run Stable-Baselines3's own DQN tests with BDQN or SU in DQN's place.

Loaded with ``-p sb3_compat_plugin --sb3-compat-algo=bdqn|su`` on the ``tests/`` folder of SB3's source
distribution (``run.py`` next to this file fetches it and runs both algorithms). Before the test modules are
imported, ``stable_baselines3.DQN`` is replaced by the chosen algorithm, so ``from stable_baselines3 import DQN``
in a test module binds it: tests parametrized over ``[A2C, PPO, DQN, ...]`` get it as their DQN case, and tests
that build ``DQN(...)`` in their body build it instead.

Only the tests that exercise it are kept: a parametrized case whose parameters include the algorithm, or a test
with no algorithm parameter whose code refers to the name ``DQN``; everything else is deselected (its non-DQN
cases test SB3's other algorithms). Known failures are listed in :data:`EXPECTED_FAILURES` with their reason and
marked ``xfail(strict=True)``: pytest counts them as ``xfailed``, a listed test that passes fails the run
(``XPASS(strict)``), and a listed test that is not collected is an error, so the list cannot go stale.
"""

import dis
import inspect
import types
from collections.abc import Iterator
from typing import Any

import pytest
import stable_baselines3
from stable_baselines3.common.base_class import BaseAlgorithm

# Imported before pytest_configure replaces DQN: sb3_bdqn (DDQN subclasses DQN) and rl_zoo3 bind the real class.
import sb3_bdqn

ALGORITHMS: dict[str, type[BaseAlgorithm]] = {"bdqn": sb3_bdqn.BDQN, "su": sb3_bdqn.SU}

# Test ids relative to the sdist's root, per algorithm: the reason each fails by design.
_FOLDER_NAME = (
    "the tensorboard run folder is named after the algorithm class (BDQN_1, SU_1), the test looks for DQN_1: "
    "SB3's naming, by design"
)
EXPECTED_FAILURES: dict[str, dict[str, str]] = {
    "bdqn": {
        "tests/test_callbacks.py::test_eval_callback_logs_are_written_with_the_correct_timestep": _FOLDER_NAME,
    },
    "su": {
        "tests/test_callbacks.py::test_eval_callback_logs_are_written_with_the_correct_timestep": _FOLDER_NAME,
    },
}


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--sb3-compat-algo",
        choices=sorted(ALGORITHMS),
        required=True,
        help="the algorithm that takes DQN's place in SB3's tests",
    )
    parser.addoption(
        "--sb3-compat-check-list",
        action="store_true",
        help="fail if a listed expected failure did not run (for a run of the whole selection)",
    )


def pytest_configure(config: pytest.Config) -> None:
    algorithm = ALGORITHMS[config.getoption("--sb3-compat-algo")]
    config.stash[_ALGORITHM] = algorithm
    stable_baselines3.DQN = algorithm  # type: ignore[misc,assignment]


_ALGORITHM = pytest.StashKey[type[BaseAlgorithm]]()


def _code_objects(code: types.CodeType) -> Iterator[types.CodeType]:
    yield code
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            yield from _code_objects(const)


def refers_to_dqn(function: Any) -> bool:
    """Whether the function's code (nested functions and lambdas included) reads a global named ``DQN``."""
    code = getattr(inspect.unwrap(function), "__code__", None)
    return code is not None and any(
        instruction.opname in {"LOAD_GLOBAL", "LOAD_NAME"} and instruction.argval == "DQN"
        for nested in _code_objects(code)
        for instruction in dis.get_instructions(nested)
    )


def exercises(item: pytest.Item, algorithm: type[BaseAlgorithm]) -> bool:
    """Whether a collected test runs ``algorithm``: as its algorithm parameter, or by name when it has none."""
    callspec = getattr(item, "callspec", None)
    params = list(callspec.params.values()) if callspec is not None else []
    algorithm_params = [p for p in params if isinstance(p, type) and issubclass(p, BaseAlgorithm)]
    if algorithm_params:
        return algorithm in algorithm_params
    return isinstance(item, pytest.Function) and refers_to_dqn(item.function)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    algorithm = config.stash[_ALGORITHM]
    expected = EXPECTED_FAILURES[config.getoption("--sb3-compat-algo")]
    kept: list[pytest.Item] = []
    deselected: list[pytest.Item] = []
    for item in items:
        (kept if exercises(item, algorithm) else deselected).append(item)
    if deselected:
        config.hook.pytest_deselected(items=deselected)
    items[:] = kept
    for item in kept:
        reason = expected.get(item.nodeid)
        if reason is not None:
            item.add_marker(pytest.mark.xfail(reason=reason, strict=True))


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    # Called in the controller for every report, also with pytest-xdist (collection happens in the workers).
    if report.when == "call" or (report.when == "setup" and not report.passed):
        _RUN.add(report.nodeid)


_RUN: set[str] = set()


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    config = session.config
    if not config.getoption("--sb3-compat-check-list") or hasattr(config, "workerinput"):
        return
    missing = sorted(set(EXPECTED_FAILURES[config.getoption("--sb3-compat-algo")]) - _RUN)
    if missing:
        config.stash[_MISSING] = missing
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


_MISSING = pytest.StashKey[list[str]]()


def pytest_terminal_summary(terminalreporter: Any, exitstatus: int, config: pytest.Config) -> None:
    name = config.getoption("--sb3-compat-algo")
    expected = EXPECTED_FAILURES[name]
    terminalreporter.section(f"SB3's DQN tests with {ALGORITHMS[name].__name__} in DQN's place")
    terminalreporter.write_line(f"{len(expected)} listed expected failure(s):")
    for nodeid, reason in sorted(expected.items()):
        terminalreporter.write_line(f"  {nodeid}: {reason}")
    for nodeid in config.stash.get(_MISSING, []):
        terminalreporter.write_line(f"ERROR: listed expected failure did not run: {nodeid}", red=True)
