"""
bsuite's scoring of the Deep Sea experiment, on plain per-episode "bad episode" flags.

Source: ``bsuite/experiments/deep_sea/analysis.py`` (``find_solution`` and ``score``):

- bsuite logs, after every episode ``k = 1, 2, ...``, the cumulative count ``total_bad_episodes``
  (an episode is *bad* when the agent took "left" while on the diagonal, see :class:`~sb3_bdqn.envs.DeepSea`)
  and computes ``avg_bad_episodes = total_bad_episodes / episode``.
- A run is *solved* at the first (1-based) episode with ``avg_bad_episodes < thresh`` (strict), looking only at
  episodes ``<= num_episodes`` (10_000, ``bsuite/experiments/deep_sea/sweep.py``). ``find_solution`` uses
  ``thresh=0.8`` by default (the plot labels in the same file say "until < 90% bad episodes", but the code
  that produces the score uses 0.8; ``deep_sea_stochastic`` also passes 0.8 and only looks at episodes >= 100).
- The score of the experiment is the fraction of sizes (bsuite sweep: ``size in range(10, 51, 2)``,
  ``mapping_seed=42``) that are solved with ``episode < 2 ** size + forgiveness`` (``forgiveness=100``),
  i.e. faster than what dithering (e.g. epsilon-greedy) exploration needs.
"""

from collections.abc import Mapping, Sequence

import numpy as np

#: ``thresh`` default of bsuite's ``deep_sea.analysis.find_solution``
BSUITE_SOLVED_THRESHOLD = 0.8
#: ``NUM_EPISODES`` of bsuite's deep_sea sweep
BSUITE_NUM_EPISODES = 10_000
#: ``forgiveness`` default of bsuite's ``deep_sea.analysis.score``
BSUITE_FORGIVENESS = 100.0


def bad_episode_fraction(bad_flags: Sequence[bool | int | float] | np.ndarray) -> np.ndarray:
    """
    Running fraction of bad episodes, bsuite's ``avg_bad_episodes = total_bad_episodes / episode``.

    :param bad_flags: Per-episode flags in episode order (truthy = bad episode), e.g. the ``bad_episode``
        column of a ``Monitor(env, info_keywords=("bad_episode",))`` log
    :return: Float array of the same length; element ``k`` is the fraction of bad episodes among the first ``k + 1``
    """
    flags = np.asarray(bad_flags, dtype=np.float64).reshape(-1)
    if flags.size == 0:
        return np.zeros(0, dtype=np.float64)
    return np.cumsum(flags != 0) / np.arange(1, flags.size + 1)


def episodes_to_solve(
    bad_flags: Sequence[bool | int | float] | np.ndarray,
    threshold: float = BSUITE_SOLVED_THRESHOLD,
    num_episodes: int | None = None,
) -> int | None:
    """
    First episode at which the running fraction of bad episodes falls strictly below ``threshold``.

    This is bsuite's ``find_solution`` for one run: the (1-based) episode number, as in bsuite's ``episode`` column.

    :param bad_flags: Per-episode flags in episode order (truthy = bad episode)
    :param threshold: bsuite's ``thresh`` (default 0.8, bsuite's default)
    :param num_episodes: Only consider the first ``num_episodes`` episodes (bsuite uses 10_000,
        :data:`BSUITE_NUM_EPISODES`); None considers all of them
    :return: The 1-based episode number, or None if the run is never solved
    """
    fraction = bad_episode_fraction(bad_flags)
    if num_episodes is not None:
        fraction = fraction[:num_episodes]
    below = np.flatnonzero(fraction < threshold)
    if below.size == 0:
        return None
    return int(below[0]) + 1


def beats_dithering(solved_at: int | None, size: int, forgiveness: float = BSUITE_FORGIVENESS) -> bool:
    """
    Whether a run counts as a success in bsuite's Deep Sea score: solved in fewer than ``2 ** size + forgiveness`` episodes.

    :param solved_at: Result of :func:`episodes_to_solve` (None = not solved)
    :param size: The Deep Sea size ``N``
    :param forgiveness: bsuite's ``forgiveness`` (default 100)
    :return: True if solved strictly before ``2 ** size + forgiveness`` episodes
    """
    return solved_at is not None and solved_at < 2**size + forgiveness


def deep_sea_score(solved_at_by_size: Mapping[int, int | None], forgiveness: float = BSUITE_FORGIVENESS) -> float:
    """
    bsuite's Deep Sea score: the fraction of sizes whose run :func:`beats_dithering`.

    :param solved_at_by_size: ``{size: episodes_to_solve(...)}`` for each size of the sweep
        (bsuite: sizes 10, 12, ..., 50)
    :param forgiveness: bsuite's ``forgiveness`` (default 100)
    :return: Score in [0, 1] (0.0 for an empty mapping)
    """
    if len(solved_at_by_size) == 0:
        return 0.0
    return float(np.mean([beats_dithering(solved_at, size, forgiveness) for size, solved_at in solved_at_by_size.items()]))
