"""
Registration of the project's algorithms, environments and preset files in rl-zoo3.

rl-zoo3 2.9 has no plugin hook for new algorithms, so this module patches its tables in place (all checked
against rl_zoo3 2.9.2):

* ``rl_zoo3.utils.ALGOS``: one dict object, imported *by name* into ``train``, ``exp_manager``, ``enjoy``,
  ``record_video``: adding keys to it in place is seen everywhere (``--algo`` choices are built inside
  ``train()`` / ``enjoy()``, after our registration).
* ``rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER`` / ``HYPERPARAMS_CONVERTER`` (imported by name into
  ``exp_manager``): same, for ``-optimize`` and ``--trial-id``.
* ``policy_kwargs`` / ``replay_buffer_class`` strings are ``eval()``-ed in the globals of ``rl_zoo3.exp_manager``
  (which has ``th``, ``nn``, ``np``...): the ``sb3_bdqn`` package is added to those globals, so yml files can name
  ``sb3_bdqn.common.torch_layers.MinAtarCNN`` or ``sb3_bdqn.common.buffers.TruncationAwareReplayBuffer``.
* Environments: MinAtar ids are registered (``minatar.gym.register_envs()``) and ``DeepSea-v0`` (``sb3_bdqn.envs``)
  before the zoo checks ``--env`` against the gymnasium registry.
* Default hyperparameter file: ``ExperimentManager`` uses ``rl_zoo3/hyperparams/{algo}.yml`` when ``-conf`` is
  absent; :func:`default_conf_file` names the project's file instead (for ``dqn``, on the env ids that the
  project's ``dqn.yml`` covers, e.g. MinAtar).

``rl_zoo3`` is imported lazily: ``import sb3_bdqn`` never needs it.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml

#: Algorithms the project adds to the zoo: name -> (module, class name).
PROJECT_ALGOS: dict[str, tuple[str, str]] = {
    "bdqn": ("sb3_bdqn.bdqn", "BDQN"),
    "su": ("sb3_bdqn.su", "SU"),
    "ddqn": ("sb3_bdqn.ddqn", "DDQN"),
}

#: Project algorithms that act by Thompson sampling (``--action-mode`` applies to them).
THOMPSON_ALGOS: tuple[str, ...] = ("bdqn", "su")

#: Zoo algorithms for which the project ships extra presets (env ids not in the project file fall back to the zoo's).
PROJECT_EXTRA_PRESETS: tuple[str, ...] = ("dqn",)

_REPO_HYPERPARAMS = Path(__file__).resolve().parents[2] / "hyperparams"


def hyperparams_file(algo: str) -> Path | None:
    """
    Locate the project's hyperparameter file for ``algo``.

    Looks in the installed package ``sb3_bdqn.hyperparams`` (the repo's ``hyperparams/`` folder, mapped by
    pyproject) first, then in the repository's ``hyperparams/`` folder (source checkout without install).

    :param algo: algorithm name (``bdqn``, ``su``, ``ddqn``, ``dqn``)
    :return: the path, or ``None`` when the project has no file for ``algo``
    """
    name = f"{algo}.yml"
    try:
        from importlib.resources import files

        candidate = files("sb3_bdqn.hyperparams").joinpath(name)
        if candidate.is_file():
            return Path(str(candidate))
    except (ModuleNotFoundError, TypeError, FileNotFoundError):
        pass
    fallback = _REPO_HYPERPARAMS / name
    return fallback if fallback.is_file() else None


def _yml_sections(path: Path) -> set[str]:
    with open(path) as file:
        content = yaml.safe_load(file) or {}
    return set(content)


def is_atari(env_id: str) -> bool:
    """
    The zoo's own test for "Atari env" (``ExperimentManager.is_atari``: the env's entry point is ALE's ``AtariEnv``),
    with the zoo's and the project's environments registered first, as ``train.py`` does.

    :param env_id: gymnasium id
    :return: whether the zoo treats ``env_id`` as an Atari env (and reads the ``atari`` preset section)
    """
    import gymnasium as gym
    import rl_zoo3.import_envs  # noqa: F401  (registers ALE's ids, as train.py does)
    from rl_zoo3.exp_manager import ExperimentManager

    register_envs(env_id)
    if env_id not in gym.envs.registry:
        raise ValueError(f"env id {env_id!r} is not registered in gymnasium (nor by rl_zoo3 / sb3_bdqn)")
    return ExperimentManager.is_atari(env_id)


def preset_section(presets: dict[str, Any], env_id: str, source: Any = "the presets") -> dict[str, Any]:
    """
    The section of a hyperparameter file that the zoo uses for ``env_id``, found as
    ``ExperimentManager.read_hyperparameters`` does: the env id, else ``atari`` for Atari ids, else ``default``.

    :param presets: the parsed yml (section name -> hyperparameters)
    :param env_id: gymnasium id
    :param source: where ``presets`` comes from (for error messages)
    :return: the section
    """
    if env_id in presets:
        return presets[env_id]
    if is_atari(env_id):
        if "atari" not in presets:
            raise ValueError(f"{source} has no {env_id!r} and no 'atari' section (the zoo needs one for Atari ids)")
        return presets["atari"]
    if "default" not in presets:
        raise ValueError(f"{source} has no {env_id!r} and no 'default' section")
    return presets["default"]


def _import_algo(algo: str) -> type:
    module_name, class_name = PROJECT_ALGOS[algo]
    return getattr(importlib.import_module(module_name), class_name)


def register_algos(strict: bool = False) -> list[str]:
    """
    Register the project's algorithms (and their Optuna sampler / converter) in rl-zoo3. Idempotent.

    :param strict: raise when an algorithm cannot be imported (default: warn and skip it, so that the zoo's
        own algorithms keep working through the same entry point)
    :return: the names registered
    """
    import rl_zoo3.exp_manager
    import rl_zoo3.hyperparams_opt as zoo_opt
    import rl_zoo3.utils

    import sb3_bdqn
    import sb3_bdqn.common.buffers  # resolvable from the yml eval namespace as `sb3_bdqn.common.<module>.<name>`
    import sb3_bdqn.common.torch_layers
    import sb3_bdqn.common.wrappers
    from sb3_bdqn.zoo.hyperparams_opt import convert_bdqn_params, convert_su_params, sample_bdqn_params, sample_su_params

    samplers: dict[str, tuple[Callable[..., dict[str, Any]], Callable[..., dict[str, Any]]]] = {
        "bdqn": (sample_bdqn_params, convert_bdqn_params),
        "su": (sample_su_params, convert_su_params),
        # DDQN has exactly DQN's hyperparameters
        "ddqn": (zoo_opt.sample_dqn_params, zoo_opt.convert_offpolicy_params),
    }
    registered = []
    for algo in PROJECT_ALGOS:
        try:
            algo_class = _import_algo(algo)
        except Exception as error:
            if strict:
                raise
            print(f"sb3_bdqn.zoo: cannot register {algo!r} ({type(error).__name__}: {error})", file=sys.stderr)
            continue
        rl_zoo3.utils.ALGOS[algo] = algo_class
        sampler, converter = samplers[algo]
        zoo_opt.HYPERPARAMS_SAMPLER[algo] = sampler
        zoo_opt.HYPERPARAMS_CONVERTER[algo] = converter
        registered.append(algo)
    # `policy_kwargs` / `replay_buffer_kwargs` strings are eval()-ed in exp_manager's globals
    vars(rl_zoo3.exp_manager).setdefault("sb3_bdqn", sb3_bdqn)
    return registered


def register_envs(env_id: str | None = None) -> None:
    """
    Register the environments the project's presets use, when ``env_id`` needs them and they are missing.

    :param env_id: the ``--env`` value (``None``: register everything available)
    """
    import gymnasium as gym

    registry = gym.envs.registry
    if env_id is not None and env_id in registry:
        return
    if env_id is None or env_id.startswith("MinAtar/"):
        try:
            from minatar.gym import register_envs as register_minatar
        except ImportError:
            pass
        else:
            if not any(name.startswith("MinAtar/") for name in registry):
                register_minatar()
    if env_id is None or "DeepSea" in env_id:
        try:
            importlib.import_module("sb3_bdqn.envs")
        except ImportError:
            pass


def default_conf_file(algo: str, env_id: str) -> Path | None:
    """
    The project file the zoo should read for ``algo`` on ``env_id`` when no ``-conf`` is given.

    :param algo: ``--algo``
    :param env_id: ``--env``
    :return: the project's yml, or ``None`` to let the zoo use its own ``hyperparams/{algo}.yml``
    """
    path = hyperparams_file(algo)
    if path is None:
        return None
    if algo in PROJECT_ALGOS:
        return path
    if algo in PROJECT_EXTRA_PRESETS and env_id in _yml_sections(path):
        return path
    return None
