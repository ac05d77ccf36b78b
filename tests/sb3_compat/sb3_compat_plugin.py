"""
Pytest plugin: run Stable-Baselines3's own DQN tests with BDQN or SU in DQN's place.

Loaded with ``-p sb3_compat_plugin --sb3-compat-algo=bdqn|su`` on the ``tests/`` folder of SB3's source
distribution (``run.py`` next to this file fetches it and runs both algorithms). Before the test modules are
imported, ``stable_baselines3.DQN`` is replaced by the chosen algorithm, so ``from stable_baselines3 import DQN``
in a test module binds it: tests parametrized over ``[A2C, PPO, DQN, ...]`` get it as their DQN case, and tests
that build ``DQN(...)`` in their body build it instead.

Only the tests that exercise it are kept: a parametrized case whose parameters include the algorithm, or a test
with no algorithm parameter whose code refers to the name ``DQN``; everything else is deselected (its non-DQN
cases test SB3's other algorithms). Known failures are listed in :data:`EXPECTED_FAILURES` with their reason and the
exception that shows it (type and message pattern, :class:`ExpectedFailure`), and marked ``xfail(strict=True)``:
pytest counts them as ``xfailed`` when they fail with that exception; one that fails with another exception fails the
run (``pytest_runtest_makereport`` below), a listed test that passes fails the run (``XPASS(strict)``), and a listed
test that is not collected is an error, so the list cannot go stale.
"""

import dis
import importlib
import inspect
import re
import types
from collections.abc import Generator, Iterator
from typing import Any, NamedTuple

import pytest
import stable_baselines3
from stable_baselines3.common.base_class import BaseAlgorithm

# Imported before pytest_configure replaces DQN: sb3_bdqn (DDQN subclasses DQN) and rl_zoo3 bind the real class.
import sb3_bdqn

ALGORITHMS: dict[str, type[BaseAlgorithm]] = {"bdqn": sb3_bdqn.BDQN, "su": sb3_bdqn.SU}


class ExpectedFailure(NamedTuple):
    """
    Why a listed test fails: the exception it ends with, or one in that exception's chain (``__cause__`` /
    ``__context__``: a check such as ``pytest.warns`` may raise its own error over it), of type ``raises`` and with a
    message (``str``) in which ``match`` is found (``re.search``). A listed test that fails otherwise fails the run.
    """

    reason: str
    #: The exception type, or its dotted name for a type of an optional package (imported when a failure is checked)
    raises: type[BaseException] | str
    match: str

    def describe(self) -> str:
        name = self.raises if isinstance(self.raises, str) else f"{self.raises.__module__}.{self.raises.__qualname__}"
        return f"{name} matching {self.match!r}"

    def found_in(self, exception: BaseException) -> bool:
        """Whether ``exception`` or an exception of its chain is this expected failure."""
        raises = self.raises
        if isinstance(raises, str):
            module, _, name = raises.rpartition(".")
            raises = getattr(importlib.import_module(module), name)
        seen: set[int] = set()
        pending: list[BaseException | None] = [exception]
        while pending:
            current = pending.pop()
            if current is None or id(current) in seen:
                continue
            seen.add(id(current))
            if isinstance(current, raises) and re.search(self.match, str(current)):
                return True
            pending += [current.__cause__, current.__context__]
        return False


# Test ids relative to the sdist's root, per algorithm: why each fails.
_FOLDER_NAME = ExpectedFailure(
    "looks for the tensorboard run folder DQN_1: SB3 names it after the algorithm (BDQN_1, SU_1), by design",
    "tensorboard.backend.event_processing.directory_watcher.DirectoryDeletedError",
    r"/DQN_1 has been permanently deleted",
)
_EPSILON_GREEDY = ExpectedFailure(
    "passes DQN's epsilon-greedy argument exploration_final_eps, which an algorithm that explores by Thompson "
    "sampling does not have: a TypeError names it",
    TypeError,
    r"unexpected keyword argument 'exploration_final_eps'",
)
#: the failed ``assert not th.allclose(param, other_param)`` of test_cnn.py's params_should_differ, after learning
_TARGET_NOT_MOVED = r"(?s)^assert not True\b.*allclose"
EXPECTED_FAILURES: dict[str, dict[str, ExpectedFailure]] = {
    "bdqn": {
        "tests/test_callbacks.py::test_eval_callback_logs_are_written_with_the_correct_timestep": _FOLDER_NAME,
        "tests/test_her.py::test_performance_her[10]": _EPSILON_GREEDY,
        "tests/test_cnn.py::test_features_extractor_target_net[False-BDQN]": ExpectedFailure(
            "after one gradient step a tau = 0.01 soft update must move every target tensor beyond th.allclose's "
            "default tolerance (1e-8 + 1e-5 |x|); BDQN's step is the paper's RMSprop (centred, eps = 0.01), whose "
            "first step moves the torso by at most 7e-5 here (most weights by ~1e-6), so the target moves by at most "
            "7e-7. The update itself is exact: tests/test_soft_target_update.py",
            AssertionError,
            _TARGET_NOT_MOVED,
        ),
        "tests/test_save_load.py::test_save_load_no_target_params": ExpectedFailure(
            "simulates a DQN saved by SB3 < 2.4 by replacing the optimizer with Adam over online and target networks; "
            "BDQN's optimizer is RMSprop and its set_parameters refuses an optimizer state saved by another optimizer "
            "class with a ValueError that says so (torch would accept it and fail at the next step; the test's "
            "pytest.warns then adds its DID NOT WARN)",
            ValueError,
            r"the saved optimizer state .* was not made by this model's RMSprop",
        ),
    },
    "su": {
        "tests/test_callbacks.py::test_eval_callback_logs_are_written_with_the_correct_timestep": _FOLDER_NAME,
        "tests/test_her.py::test_performance_her[10]": _EPSILON_GREEDY,
        "tests/test_n_step_replay.py::test_run[SU]": ExpectedFailure(
            "n-step replay: SU's successor-feature target needs phi(s_k, a_k) at every step of an n-step return, which "
            "SB3's n-step buffer does not keep, so SU refuses n_steps > 1 with a ValueError that says so",
            ValueError,
            r"n_steps must be 1, got 3",
        ),
        "tests/test_cnn.py::test_features_extractor_target_net[False-SU]": ExpectedFailure(
            "needs every online tensor to train away from the target on an image env whose rewards are all 0; from "
            "SU's default w = 0 (the tabular code's, kept by measurement: benchmarks/su_weights_init.py) w and phi get "
            "no gradient there (w = 0 is a fixed point, phi's gradient carries a factor w), so they rightly stay put; "
            "with reward_weights_init='xavier' (the Atari code's) the test passes. The soft update itself is exact: "
            "tests/test_soft_target_update.py",
            AssertionError,
            _TARGET_NOT_MOVED,
        ),
    },
}


#: Tests that assert wall-clock speeds (``time/fps``): marked ``sb3_compat_timing``, so that run.py runs them on their
#: own, not beside other tests on the same cores.
TIMING_TESTS = ("tests/test_logger.py::test_fps_logger",)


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
    config.addinivalue_line("markers", "sb3_compat_timing: asserts a wall-clock speed (run without other tests beside it)")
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
        failure = expected.get(item.nodeid)
        if failure is not None:
            item.add_marker(pytest.mark.xfail(reason=f"{failure.reason} [{failure.describe()}]", strict=True))
            item.stash[_EXPECTED] = failure
        if item.nodeid.split("[")[0] in TIMING_TESTS:
            item.add_marker(pytest.mark.sb3_compat_timing)


_EXPECTED = pytest.StashKey[ExpectedFailure]()


@pytest.hookimpl(wrapper=True, tryfirst=True)
def pytest_runtest_makereport(
    item: pytest.Item, call: pytest.CallInfo[None]
) -> Generator[None, pytest.TestReport, pytest.TestReport]:
    """
    A listed test that xfailed for another exception than its listed one fails. Runs around pytest's xfail handling
    (tryfirst: outermost), so it sees the report after that marked the failure as expected.
    """
    report = yield
    failure = item.stash.get(_EXPECTED, None)
    if failure is None or call.excinfo is None or not hasattr(report, "wasxfail"):
        return report
    if not failure.found_in(call.excinfo.value):
        del report.wasxfail
        report.outcome = "failed"
        report.sections.append(
            (
                "sb3-compat: not the listed expected failure",
                f"listed: {failure.describe()} ({failure.reason})\nraised: {call.excinfo.typename}: {call.excinfo.value}",
            )
        )
    return report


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
    for nodeid, failure in sorted(expected.items()):
        terminalreporter.write_line(f"  {nodeid}: {failure.describe()}: {failure.reason}")
    for nodeid in config.stash.get(_MISSING, []):
        terminalreporter.write_line(f"ERROR: listed expected failure did not run: {nodeid}", red=True)
