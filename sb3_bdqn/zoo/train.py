"""
``sb3-bdqn-train``: rl-zoo3's ``train.py`` with the project's algorithms registered.

``train()`` runs unchanged, so every zoo flag keeps working. Two changes around it: without ``-conf`` the
project's preset file is passed (:func:`~sb3_bdqn.zoo.registration.default_conf_file`), and
``rl_zoo3.train.ExperimentManager`` (looked up by name in ``train()``) is replaced while it runs by a subclass
(:func:`_experiment_manager_class`) that gives the evaluation env the preset's ``env_kwargs`` too: the zoo passes a
preset's ``env_kwargs`` (e.g. the MinAtar presets' ``max_episode_steps``) to the training env only, unless
``--env-kwargs`` is given on the command line.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from typing import Any

from sb3_bdqn.zoo.registration import default_conf_file, register_algos, register_envs


def _peek_args(argv: Sequence[str]) -> argparse.Namespace:
    """Read ``--algo``, ``--env`` and ``-conf`` the way the zoo's parser will (prefixes allowed)."""
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--algo", default="ppo")
    parser.add_argument("--env", default="CartPole-v1")
    parser.add_argument("-conf", "--conf-file", default=None)
    known, _ = parser.parse_known_args(list(argv))
    return known


def _with_default_conf(argv: Sequence[str]) -> list[str]:
    argv = list(argv)
    if any(a in ("-h", "--help") for a in argv):
        return argv
    peek = _peek_args(argv)
    if peek.conf_file is None:
        conf = default_conf_file(peek.algo, peek.env)
        if conf is not None:
            argv += ["--conf-file", str(conf)]
    return argv


def run_zoo_main(main: Callable[[], None], argv: Sequence[str], prog: str) -> None:
    old_argv = sys.argv
    sys.argv = [prog, *argv]
    try:
        main()
    finally:
        sys.argv = old_argv


def train_main(argv: Sequence[str] | None = None) -> None:
    """
    ``sb3-bdqn-train`` / ``python train.py``: rl-zoo3's ``train.py`` with ``bdqn``, ``su`` and ``ddqn`` registered.

    :param argv: command-line arguments (default: ``sys.argv[1:]``), exactly the zoo's flags
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    register_algos()
    # Importing rl_zoo3.train registers the zoo's own envs (ALE, NoVel, ...)
    import rl_zoo3.train

    register_envs(_peek_args(argv).env)
    # train() looks ExperimentManager up in its module's globals
    zoo_globals = vars(rl_zoo3.train)
    zoo_manager = zoo_globals["ExperimentManager"]
    zoo_globals["ExperimentManager"] = _experiment_manager_class()
    try:
        run_zoo_main(rl_zoo3.train.train, _with_default_conf(argv), "train.py")
    finally:
        zoo_globals["ExperimentManager"] = zoo_manager


def _experiment_manager_class() -> Any:
    """:return: the zoo's ``ExperimentManager`` with one change (defined here: ``rl_zoo3`` is imported lazily)"""
    from rl_zoo3.exp_manager import ExperimentManager

    class ProjectExperimentManager(ExperimentManager):
        """
        The zoo's ``ExperimentManager``; the evaluation env also gets the preset's ``env_kwargs``.

        The zoo sets ``eval_env_kwargs`` from the command line before it reads the preset, so a preset's
        ``env_kwargs`` (or ``-params env_kwargs:...``) reach the training env only: with the MinAtar presets'
        ``max_episode_steps`` the evaluation episodes would have no time limit. As the zoo already does for
        ``--env-kwargs``, the evaluation env here gets the training env's kwargs unless ``--eval-env-kwargs`` is given.
        """

        def _preprocess_hyperparams(self, hyperparams: dict[str, Any]) -> Any:
            processed = super()._preprocess_hyperparams(hyperparams)
            if self._eval_env_kwargs_args is None:
                self.eval_env_kwargs = self.env_kwargs
            return processed

    return ProjectExperimentManager
