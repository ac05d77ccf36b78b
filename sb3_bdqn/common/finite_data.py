"""
Non-finite environment data refused at the step it arrives, before anything is stored or trained on.

A NaN or inf reward or observation that reaches the replay buffer turns the networks' weights (and the posterior
statistics) non-finite at the next gradient step or refresh, far from its cause. :class:`FiniteDataCallback` runs
first among the callbacks of every environment step, after ``env.step()`` and before SB3 stores the transition, so
the model keeps the weights, buffer and statistics it had before that step and can be saved.
"""

import math
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback


class NonFiniteDataError(ValueError):
    """Raised when an environment returns a NaN or inf reward or observation."""


def _non_finite_row(values: Any) -> int | None:
    """Index of the first row (environment) holding a NaN or inf, or None; only floating arrays can."""
    array = np.asarray(values)
    if array.dtype.kind not in "fc":
        return None
    finite = np.isfinite(array.reshape(array.shape[0], -1)).all(axis=1) if array.ndim > 1 else np.isfinite(array)
    if finite.all():
        return None
    return int(np.flatnonzero(~finite)[0])


def _surely_finite(values: np.ndarray) -> bool:
    """
    True when every value is finite, from one sum (NaN and inf propagate through it; summed as Python floats for
    small arrays, faster than a ufunc call). False sends to the exact check, which also clears a sum that overflowed.
    """
    if values.size <= 256:
        return math.isfinite(sum(values.ravel().tolist()))
    return math.isfinite(values.sum())


def _fields(observations: Any, name: str) -> list[tuple[str, Any]]:
    if isinstance(observations, dict):
        return [(f"{name}[{key!r}]", value) for key, value in observations.items()]
    return [(name, observations)]


def check_finite(num_timesteps: int, fields: list[tuple[str, Any]], env_offset: int | None = None) -> None:
    """
    :param num_timesteps: the model's step count, named in the error
    :param fields: (name, values with one row per environment) pairs
    :param env_offset: the environment of a single-row field (default: the row index)
    :raises NonFiniteDataError: naming the step, the environment and the field
    """
    for field, values in fields:
        row = _non_finite_row(values)
        if row is not None:
            env_index = row if env_offset is None else env_offset
            value = np.asarray(values)[row]
            raise NonFiniteDataError(
                f"environment {env_index} returned a non-finite {field} at step {num_timesteps} (num_timesteps): "
                f"{value if np.ndim(value) == 0 else 'contains ' + str(value[~np.isfinite(value)][:3].tolist())}. "
                "Nothing of this step was stored or trained on; the model is as it was before it and can be saved. "
                "SB3's VecCheckNan wrapper finds where an environment produces it."
            )


class FiniteDataCallback(BaseCallback):
    """
    Refuse non-finite data with :class:`NonFiniteDataError`: the observations the training starts from, then at
    every step the rewards, the new observations and the terminal observations of the episodes that just ended.
    Integer observations (images, indices) cannot hold NaN or inf and are not looked at.
    """

    def _on_training_start(self) -> None:
        space = self.model.observation_space
        subspaces = space.spaces.values() if isinstance(space, spaces.Dict) else [space]
        self._float_observations = any(sub.dtype is None or np.dtype(sub.dtype).kind in "fc" for sub in subspaces)
        last_obs = self.model._last_obs  # type: ignore[attr-defined]
        if last_obs is not None:
            check_finite(self.num_timesteps, _fields(last_obs, "observation (from reset)"))

    def _on_step(self) -> bool:
        # One sum per array on the path every step takes (NaN and inf propagate through a sum): the exact check runs
        # only after it. Rewards, one per environment, are summed as Python floats, faster than a ufunc call.
        step = self.locals
        if not math.isfinite(sum(step["rewards"].tolist())):
            check_finite(self.num_timesteps, [("reward", step["rewards"])])
        if not self._float_observations:
            return True
        new_obs = step["new_obs"]
        if isinstance(new_obs, dict) or not _surely_finite(new_obs):
            check_finite(self.num_timesteps, _fields(new_obs, "observation"))
        dones = step["dones"]
        if any(dones.tolist()):
            for env_index in np.flatnonzero(dones):
                terminal = step["infos"][env_index].get("terminal_observation")
                if terminal is not None:
                    if isinstance(terminal, dict):
                        terminal = {key: np.asarray(value)[None] for key, value in terminal.items()}
                    else:
                        terminal = np.asarray(terminal)[None]
                    check_finite(self.num_timesteps, _fields(terminal, "terminal observation"), env_offset=int(env_index))
        return True
