"""
Checks of constructor arguments, each raising a ``ValueError`` that names the parameter and the accepted values.

Strings are refused with a hint: YAML 1.1 reads ``1e-3`` (no dot) as a string, so a preset written that way would
otherwise fail far from its cause.
"""

import math
import numbers
from collections.abc import Mapping
from typing import Any

from stable_baselines3.common.type_aliases import TrainFreq, TrainFrequencyUnit


def got(value: Any) -> str:
    """``got <value>`` for an error message, with a hint when a number came as a string (as YAML gives ``1e-3``)."""
    if isinstance(value, str):
        try:
            float(value)
        except ValueError:
            return f"got {value!r}"
        return f"got the string {value!r} (in YAML, write numbers such as 1e-3 as 1.0e-3 or !!float 1e-3)"
    return f"got {value!r}"


def check_int(name: str, value: Any, minimum: int = 1, allowed: tuple[int, ...] = ()) -> None:
    """
    :param name: the parameter's name
    :param value: an integer >= ``minimum`` (or one of ``allowed``); not a bool or a float
    """
    if isinstance(value, numbers.Integral) and not isinstance(value, bool) and (int(value) >= minimum or value in allowed):
        return
    accepted = f"an integer >= {minimum}" + "".join(f" or {special}" for special in allowed)
    raise ValueError(f"{name} must be {accepted}, {got(value)}")


def check_float(
    name: str,
    value: Any,
    low: float = -math.inf,
    high: float = math.inf,
    low_open: bool = False,
    high_open: bool = False,
    allow_none: bool = False,
) -> None:
    """
    :param name: the parameter's name
    :param value: a finite real number in the interval from ``low`` to ``high`` (open where asked), or None if allowed
    """
    if value is None and allow_none:
        return
    if isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value):
        number = float(value)
        if (number > low if low_open else number >= low) and (number < high if high_open else number <= high):
            return
    if low == -math.inf and high == math.inf:
        accepted = "a finite number"
    elif high == math.inf:
        accepted = f"a finite number {'>' if low_open else '>='} {low:g}"
    else:
        accepted = f"a number in {'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
    raise ValueError(f"{name} must be {accepted}{' or None' if allow_none else ''}, {got(value)}")


def check_learning_rate(value: Any) -> None:
    """:param value: a finite number > 0, or a schedule (a callable of the progress remaining)"""
    if not callable(value):
        check_float("learning_rate", value, low=0.0, low_open=True)


def check_train_freq(value: Any) -> None:
    """:param value: an integer >= 1, or ``(frequency >= 1, "step" | "episode")``"""
    if isinstance(value, TrainFreq):
        value = (value.frequency, value.unit.value)
    if isinstance(value, tuple | list) and len(value) == 2:
        frequency, unit = value
        units = [member.value for member in TrainFrequencyUnit]
        if isinstance(unit, TrainFrequencyUnit):
            unit = unit.value
        if unit not in units:
            raise ValueError(f"train_freq's unit must be one of {units}, {got(unit)}")
        check_int("train_freq's frequency", frequency)
        return
    check_int("train_freq", value)


def check_off_policy_arguments(arguments: Mapping[str, Any], max_grad_norm_optional: bool = True) -> None:
    """
    The numeric arguments that BDQN, SU and DDQN share with SB3's DQN, with DQN's meanings.

    :param arguments: the constructor's arguments by name (its ``locals()``)
    :param max_grad_norm_optional: whether ``max_grad_norm=None`` (no clipping) is accepted (not by DQN's ``train``)
    """
    check_learning_rate(arguments["learning_rate"])
    check_int("buffer_size", arguments["buffer_size"])
    check_int("learning_starts", arguments["learning_starts"], minimum=0)
    check_int("batch_size", arguments["batch_size"])
    check_float("tau", arguments["tau"], low=0.0, high=1.0)
    check_float("gamma", arguments["gamma"], low=0.0, high=1.0)
    check_train_freq(arguments["train_freq"])
    check_int("gradient_steps", arguments["gradient_steps"], minimum=0, allowed=(-1,))
    check_int("n_steps", arguments["n_steps"])
    check_int("target_update_interval", arguments["target_update_interval"])
    check_float("max_grad_norm", arguments["max_grad_norm"], low=0.0, low_open=True, allow_none=max_grad_norm_optional)
    check_int("stats_window_size", arguments["stats_window_size"])
    check_int("verbose", arguments["verbose"], minimum=0)
    if arguments["seed"] is not None:
        check_int("seed", arguments["seed"], minimum=0)
