"""rl-zoo3 integration: register ``bdqn`` / ``su`` / ``ddqn`` in the zoo and run the zoo's own train / enjoy / record_video.

rl-zoo3 2.9 has no plugin hook for new algorithms, so this module patches its tables in place and then calls
``rl_zoo3.train.train()`` (or ``rl_zoo3.enjoy.enjoy()`` ...) unchanged; every zoo flag keeps working.
Patch points (all checked against rl_zoo3 2.9.2):

* ``rl_zoo3.utils.ALGOS``: one dict object, imported *by name* into ``train``, ``exp_manager``, ``enjoy``,
  ``record_video``: adding keys to it in place is seen everywhere (``--algo`` choices are built inside
  ``train()`` / ``enjoy()``, after our registration).
* ``rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER`` / ``HYPERPARAMS_CONVERTER`` (imported by name into
  ``exp_manager``): same, for ``-optimize`` and ``--trial-id``.
* Default hyperparameter file: ``ExperimentManager`` uses ``rl_zoo3/hyperparams/{algo}.yml`` when ``-conf`` is
  absent. For the project's algorithms (and for ``dqn`` on the env ids that the project's ``dqn.yml`` covers,
  e.g. MinAtar) :func:`train_main` inserts ``--conf-file <project yml>`` into the command line.
* ``policy_kwargs`` / ``replay_buffer_class`` strings are ``eval()``-ed in the globals of ``rl_zoo3.exp_manager``
  (which has ``th``, ``nn``, ``np``...): the ``sb3_bdqn`` package is added to those globals, so yml files can name
  ``sb3_bdqn.zoo_utils.MinAtarCNN`` or ``sb3_bdqn.buffers.TruncationAwareReplayBuffer``.
* ``enjoy()`` / ``record_video()`` keep a *local* list ``off_policy_algos`` (used to load off-policy agents with
  ``buffer_size=1``), which cannot be patched; while they run, ``ALGOS[algo]`` for the project's algorithms is
  replaced by :class:`_InferenceLoader`, whose ``load`` adds the same overrides (and the BDQN / SU action mode).
* Environments: MinAtar ids are registered (``minatar.gym.register_envs()``) and ``DeepSea-v0`` (``sb3_bdqn.envs``)
  before the zoo checks ``--env`` against the gymnasium registry.
* ``rl_zoo3.train.ExperimentManager`` (looked up by name in ``train()``) is replaced during :func:`train_main` by
  a subclass (``_experiment_manager_class``) that gives the evaluation env the preset's ``env_kwargs`` too: the zoo passes a
  preset's ``env_kwargs`` (e.g. the MinAtar presets' ``max_episode_steps``) to the training env only, unless
  ``--env-kwargs`` is given on the command line.

``rl_zoo3`` is imported lazily: ``import sb3_bdqn`` never needs it.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
import yaml

#: Algorithms the project adds to the zoo: name -> (module, class name).
PROJECT_ALGOS: dict[str, tuple[str, str]] = {
    "bdqn": ("sb3_bdqn", "BDQN"),
    "su": ("sb3_bdqn.su", "SU"),
    "ddqn": ("sb3_bdqn.ddqn", "DDQN"),
}

#: Project algorithms that act by Thompson sampling (``--action-mode`` applies to them).
THOMPSON_ALGOS: tuple[str, ...] = ("bdqn", "su")

#: Zoo algorithms for which the project ships extra presets (env ids not in the project file fall back to the zoo's).
PROJECT_EXTRA_PRESETS: tuple[str, ...] = ("dqn",)

#: Values of ``--action-mode`` for :func:`enjoy_main` and what they map to in the zoo.
ACTION_MODES = ("mean", "thompson")

_REPO_HYPERPARAMS = Path(__file__).resolve().parent.parent / "hyperparams"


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
    import sb3_bdqn.buffers  # makes `sb3_bdqn.buffers` / `sb3_bdqn.zoo_utils` resolvable in the yml eval namespace
    import sb3_bdqn.zoo_utils

    from .hyperparams_opt import convert_bdqn_params, convert_su_params, sample_bdqn_params, sample_su_params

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


def _peek_args(argv: Sequence[str]) -> argparse.Namespace:
    """Read ``--algo``, ``--env`` and ``-conf`` the way the zoo's parser will (prefixes allowed)."""
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--algo", default="ppo")
    parser.add_argument("--env", default="CartPole-v1")
    parser.add_argument("-conf", "--conf-file", default=None)
    known, _ = parser.parse_known_args(list(argv))
    return known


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


def _run_zoo_main(main: Callable[[], None], argv: Sequence[str], prog: str) -> None:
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
        _run_zoo_main(rl_zoo3.train.train, _with_default_conf(argv), "train.py")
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


class _InferenceLoader:
    """
    Stands in for ``ALGOS[algo]`` while the zoo's ``enjoy()`` / ``record_video()`` run.

    Those functions load off-policy agents with ``buffer_size=1`` (and ``optimize_memory_usage=False``) only for
    the algorithms of a list local to the function, which the project's algorithms are not in; without the
    override a BDQN or SU Atari agent would allocate its 1M-transition buffer just to play.
    With ``thompson_resample`` the loaded model draws a new Thompson sample at each episode start.
    """

    def __init__(self, algo_class: Any, thompson_resample: bool = False) -> None:
        self.algo_class = algo_class
        self.thompson_resample = thompson_resample
        self.__name__ = algo_class.__name__

    def load(self, path: Any, *args: Any, **kwargs: Any) -> Any:
        kwargs.setdefault("buffer_size", 1)
        kwargs["optimize_memory_usage"] = False
        model = self.algo_class.load(path, *args, **kwargs)
        if self.thompson_resample:
            _resample_on_episode_start(model)
        return model


def _thompson_draws(model: Any) -> th.Tensor | None:
    """
    The per-environment draws that ``model.policy.thompson_actions(obs, draws)`` acts on (row i: environment i).

    BDQN: ``policy.blr_head.thompson_weights`` (one ``W`` per environment); SU: ``policy.posterior.thompson_noise``
    (one ``eps_i`` per environment, the draw being ``w + eps_i``). Read it after each redraw: a redraw for another
    number of environments replaces the tensor.

    :param model: a loaded model
    :return: the draws, or ``None`` for a model that has neither
    """
    policy = model.policy
    if not callable(getattr(policy, "thompson_actions", None)):
        return None
    head = getattr(policy, "blr_head", None)
    if head is not None:
        return head.thompson_weights
    posterior = getattr(policy, "posterior", None)
    if posterior is not None:
        return posterior.thompson_noise
    return None


def _resample_on_episode_start(model: Any) -> None:
    """
    Make ``model.predict`` draw a new Thompson sample for each environment whose episode starts, and act in
    environment i on its own draw i.

    BDQN keeps one draw of ``W`` per environment, SU one draw of the noise ``eps`` on ``w``; for both,
    ``resample_weights(indices)`` redraws those of the listed environments (``None``: all of them, as many as
    ``model.n_envs``) and ``policy.thompson_actions(obs, draws)`` acts row i on draw i.

    :param model: a loaded BDQN or SU (any other model keeps its behaviour, with a warning)
    """
    resample = getattr(model, "resample_weights", None)
    if not callable(resample) or _thompson_draws(model) is None:
        print("sb3_bdqn.zoo: this model has no resampling method; the loaded Thompson sample is kept", file=sys.stderr)
        return
    predict = model.predict

    def predict_with_resample(observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = False):
        if deterministic or episode_start is None:
            return predict(observation, state=state, episode_start=episode_start, deterministic=deterministic)
        starts = np.flatnonzero(episode_start)
        if len(episode_start) != model.n_envs:
            # The model was saved with the training env count; it now plays in len(episode_start) envs and
            # needs one draw per env (the zoo loads models without their env, so n_envs is not updated)
            model.n_envs = len(episode_start)
            resample()
        elif starts.size == len(episode_start):
            resample()
        elif starts.size:
            resample(indices=starts.tolist())
        # predict() acts on the first draw for every row; here env i acts on its own draw i, as in learn()
        policy = model.policy
        policy.set_training_mode(False)
        obs_tensor, vectorized = policy.obs_to_tensor(observation)
        with th.no_grad():
            actions = policy.thompson_actions(obs_tensor, _thompson_draws(model))[0]
        actions_np = actions.cpu().numpy()
        return (actions_np if vectorized else actions_np[0]), state

    model.predict = predict_with_resample


def _ensure_hub_loader_importable() -> None:
    """
    ``rl_zoo3.enjoy`` imports ``rl_zoo3.load_from_hub`` (for the Hugging Face download of ``rl-trained-agents``),
    which needs ``requests``. When ``requests`` is missing, install a stand-in module whose ``download_from_hub``
    raises, so that local agents can still be played.
    """
    try:
        import rl_zoo3.load_from_hub  # noqa: F401
    except ImportError as error:
        import types

        stub = types.ModuleType("rl_zoo3.load_from_hub")
        message = f"downloading agents from the Hugging Face hub needs `pip install requests` ({error})"

        def download_from_hub(*args: Any, **kwargs: Any) -> None:
            raise ImportError(message)

        stub.download_from_hub = download_from_hub  # type: ignore[attr-defined]
        sys.modules["rl_zoo3.load_from_hub"] = stub


def _enjoy_like_main(main_module: str, argv: Sequence[str] | None, prog: str) -> None:
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument(
        "--action-mode",
        choices=ACTION_MODES,
        default=None,
        help="BDQN / SU actions: 'mean' = greedy on the posterior mean (deterministic), "
        "'thompson' = greedy on a Thompson sample of the weights, redrawn at each episode start, each env on its "
        "own draw (stochastic). "
        "Default: the zoo's rule (deterministic, except stochastic on Atari / MiniGrid).",
    )
    parser.add_argument("--algo", default="ppo")
    parser.add_argument("--env", default="CartPole-v1")
    known, rest = parser.parse_known_args(list(sys.argv[1:] if argv is None else argv))
    zoo_argv = [*rest, "--algo", known.algo, "--env", known.env]
    if known.action_mode == "mean":
        zoo_argv.append("--deterministic")
    elif known.action_mode == "thompson":
        zoo_argv.append("--stochastic")
    if any(a in ("-h", "--help") for a in rest):
        print(
            "sb3_bdqn: extra flag --action-mode {mean,thompson} (BDQN / SU: posterior mean or Thompson sample); "
            "the zoo's flags follow.\n"
        )

    register_algos()
    import rl_zoo3.utils

    _ensure_hub_loader_importable()
    if main_module == "rl_zoo3.enjoy":
        import rl_zoo3.enjoy

        main: Callable[[], None] = rl_zoo3.enjoy.enjoy
    else:
        # rl_zoo3/record_video.py is a script (all of it under `if __name__ == "__main__"`): run it as __main__
        import runpy

        def main() -> None:
            runpy.run_module(main_module, run_name="__main__")

    register_envs(known.env)
    saved = dict(rl_zoo3.utils.ALGOS)
    if known.algo in PROJECT_ALGOS and known.algo in rl_zoo3.utils.ALGOS:
        algo_class = rl_zoo3.utils.ALGOS[known.algo]
        loader = _InferenceLoader(algo_class, thompson_resample=known.action_mode == "thompson")
        rl_zoo3.utils.ALGOS[known.algo] = loader  # type: ignore[assignment]
        if known.algo in THOMPSON_ALGOS:
            mode = known.action_mode or "zoo default (mean; Thompson on Atari/MiniGrid)"
            print(f"{algo_class.__name__} action mode: {mode}")
    try:
        _run_zoo_main(main, zoo_argv, prog)
    finally:
        rl_zoo3.utils.ALGOS.clear()
        rl_zoo3.utils.ALGOS.update(saved)


def enjoy_main(argv: Sequence[str] | None = None) -> None:
    """
    ``sb3-bdqn-enjoy`` / ``python enjoy.py``: rl-zoo3's ``enjoy.py`` for the project's algorithms (and the zoo's).

    Extra flag ``--action-mode {mean,thompson}`` (BDQN, SU): posterior-mean (greedy, deterministic) or Thompson
    (greedy on a posterior sample, redrawn each episode, each environment on its own draw) actions.

    :param argv: command-line arguments (default: ``sys.argv[1:]``)
    """
    _enjoy_like_main("rl_zoo3.enjoy", argv, "enjoy.py")


def record_video_main(argv: Sequence[str] | None = None) -> None:
    """
    ``python record_video.py``: rl-zoo3's ``record_video.py`` with the project's algorithms (same extra flag
    ``--action-mode`` as :func:`enjoy_main`).

    :param argv: command-line arguments (default: ``sys.argv[1:]``)
    """
    _enjoy_like_main("rl_zoo3.record_video", argv, "record_video.py")
