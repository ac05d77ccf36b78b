"""
``sb3-bdqn-train``: rl-zoo3's ``train.py`` with the project's algorithms registered.

``train()`` runs unchanged, so every zoo flag keeps working. Two changes around it: without ``-conf`` the
project's preset file is passed (:func:`~sb3_bdqn.zoo.registration.default_conf_file`), and
``rl_zoo3.train.ExperimentManager`` (looked up by name in ``train()``) is replaced while it runs by a subclass
(:func:`_experiment_manager_class`) that gives the evaluation env the preset's ``env_kwargs`` too: the zoo passes a
preset's ``env_kwargs`` (e.g. the MinAtar presets' ``max_episode_steps``) to the training env only, unless
``--env-kwargs`` is given on the command line. The same subclass pauses and resumes runs (:mod:`sb3_bdqn.zoo.resume`):
``--resumable``, the one flag added to the zoo's, makes SIGTERM pause the run, and ``-i`` with a paused run's model
resumes it.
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

    :param argv: command-line arguments (default: ``sys.argv[1:]``): the zoo's flags, and ``--resumable`` (SIGTERM
        pauses the run at the next episode end so that ``-i <run folder>/<ENV>.zip`` resumes it:
        :mod:`sb3_bdqn.zoo.resume`)
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    resumable = "--resumable" in argv
    argv = [arg for arg in argv if arg != "--resumable"]
    register_algos()
    # Importing rl_zoo3.train registers the zoo's own envs (ALE, NoVel, ...)
    import rl_zoo3.train

    register_envs(_peek_args(argv).env)
    # train() looks ExperimentManager up in its module's globals
    zoo_globals = vars(rl_zoo3.train)
    zoo_manager = zoo_globals["ExperimentManager"]
    zoo_globals["ExperimentManager"] = _experiment_manager_class(resumable)
    try:
        run_zoo_main(rl_zoo3.train.train, _with_default_conf(argv), "train.py")
    finally:
        zoo_globals["ExperimentManager"] = zoo_manager


def _experiment_manager_class(resumable: bool = False) -> Any:
    """
    :param resumable: whether SIGTERM pauses the run (:class:`~sb3_bdqn.zoo.resume.PauseOnSignal`)
    :return: the zoo's ``ExperimentManager`` with two changes (defined here: ``rl_zoo3`` is imported lazily)
    """
    from rl_zoo3.exp_manager import ExperimentManager

    from sb3_bdqn.zoo.resume import ContinueStepCount, PauseOnSignal, load_callback_states, read_paused

    class ProjectExperimentManager(ExperimentManager):
        """
        The zoo's ``ExperimentManager``; the evaluation env also gets the preset's ``env_kwargs``, and runs pause
        and resume.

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

        def learn(self, model: Any) -> None:
            paused = read_paused(self.trained_agent) if self.continue_training else None
            if paused is not None:
                if self.n_timesteps <= paused["num_timesteps"]:
                    raise ValueError(
                        f"-n {self.n_timesteps}: the paused run {self.trained_agent} has done {paused['num_timesteps']} "
                        "steps already; resume it with its own -n (its total budget)"
                    )
                load_callback_states(self.callbacks, paused["callbacks"])
                for callback in self.callbacks:  # called once per step: periodic ones (evaluation...) keep their period
                    callback.n_calls = paused["num_timesteps"] // self.n_envs
                self.callbacks = [ContinueStepCount(paused["num_timesteps"], paused["episode_num"]), *self.callbacks]
            if resumable:
                self.callbacks = [PauseOnSignal(self.save_path, self.callbacks)]
            super().learn(model)

    return ProjectExperimentManager
