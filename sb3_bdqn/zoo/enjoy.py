"""
``sb3-bdqn-enjoy`` / ``sb3-bdqn-record-video``: rl-zoo3's ``enjoy.py`` and ``record_video.py`` for the project's
algorithms, with an extra flag ``--action-mode {mean,thompson}``.

``enjoy()`` / ``record_video()`` keep a *local* list ``off_policy_algos`` (used to load off-policy agents with
``buffer_size=1``), which cannot be patched; while they run, ``ALGOS[algo]`` for the project's algorithms is
replaced by :class:`_InferenceLoader`, whose ``load`` adds the same overrides (and the BDQN / SU action mode).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch as th

from sb3_bdqn.zoo.registration import PROJECT_ALGOS, THOMPSON_ALGOS, register_algos, register_envs
from sb3_bdqn.zoo.train import run_zoo_main

#: Values of ``--action-mode`` for :func:`enjoy_main` and what they map to in the zoo.
ACTION_MODES = ("mean", "thompson")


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
        run_zoo_main(main, zoo_argv, prog)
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
