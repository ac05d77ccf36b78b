"""
bsuite's scoring of the Deep Sea experiment, on plain per-episode "bad episode" flags.

Source: ``bsuite/experiments/deep_sea/analysis.py`` (``find_solution`` and ``score``, bsuite 0.3.6):

- bsuite logs the cumulative count ``total_bad_episodes`` (an episode is *bad* when the agent took "left" while on
  the diagonal, see :class:`~sb3_bdqn.envs.DeepSea`) and computes ``avg_bad_episodes = total_bad_episodes / episode``.
  Its logging wrapper (``bsuite/utils/wrappers.py``, ``_logarithmic_logging``) writes a row only at the episodes
  ``{1, 1.2, 1.4, 1.7, 2, 2.5, 3, 4, ..., 9} x 10^k`` (1..10, 12, 14, 17, 20, 25, 30, 40, ..., 10000:
  :func:`bsuite_logged_episodes`), so bsuite's solve time is the first *logged* episode below the threshold
  (``logged_only=True`` here); the per-episode first crossing is never later.
- A run is *solved* at the first (1-based) episode with ``avg_bad_episodes < thresh`` (strict), looking only at
  episodes ``<= num_episodes`` (10_000, ``bsuite/experiments/deep_sea/sweep.py``). ``find_solution``'s default
  ``thresh`` is 0.9 (0.8 until bsuite commit b26b429, Oct 2022): solved once >= 10% of all episodes so far were
  good. The project also reports 0.8.
- bsuite's stochastic variant (``deep_sea_stochastic``, ``bsuite/experiments/deep_sea_stochastic/analysis.py``)
  keeps only the rows of episodes ``>= 100`` and uses ``thresh=0.8``: a few good episodes can be luck of the
  environment's noise there (:data:`BSUITE_STOCHASTIC_THRESHOLD`, :data:`BSUITE_STOCHASTIC_MIN_EPISODE`,
  :func:`bsuite_solve_rule`). Its sweep and its score are the deterministic experiment's.
- The score of the experiment is the fraction of sizes (bsuite sweep: ``size in range(10, 51, 2)``,
  ``mapping_seed=42``) that are solved with ``episode < 2 ** size + forgiveness`` (``forgiveness=100``),
  i.e. faster than what dithering (e.g. epsilon-greedy) exploration needs.

:class:`StopWhenDeepSeaSolved` is an SB3 callback that ends training once that criterion is met (the score cannot
change afterwards), usable from the zoo's ``callback:`` hyperparameter.
"""

from collections.abc import Mapping, Sequence

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

#: ``thresh`` default of bsuite's ``deep_sea.analysis.find_solution`` (since Oct 2022; 0.8 before)
BSUITE_SOLVED_THRESHOLD = 0.9
#: The threshold bsuite used until Oct 2022 (still reported by the project)
BSUITE_LEGACY_THRESHOLD = 0.8
#: ``thresh`` of bsuite's ``deep_sea_stochastic.analysis.find_solution``
BSUITE_STOCHASTIC_THRESHOLD = 0.8
#: bsuite's ``deep_sea_stochastic`` analysis only looks at episodes from this one on
BSUITE_STOCHASTIC_MIN_EPISODE = 100
#: Sizes of bsuite's deep_sea sweep (``range(10, 51, 2)``)
BSUITE_SIZES = tuple(range(10, 51, 2))
#: Mantissas of bsuite's ``_logarithmic_logging`` (``bsuite/utils/wrappers.py``)
_LOG_RATIOS = (1.0, 1.2, 1.4, 1.7, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0)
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


def is_bsuite_logged(episode: int) -> bool:
    """
    Whether bsuite's logging wrapper writes a row after this (1-based) episode (its ``_logarithmic_logging``).

    :param episode: 1-based episode number
    :return: True for 1..10, 12, 14, 17, 20, 25, 30, 40, ..., 100, 120, ... (mantissas 1, 1.2, 1.4, 1.7, 2, 2.5, 3..9)
    """
    if episode < 1:
        return False
    exponent = np.floor(np.log10(episode))
    return any(episode == 10**exponent * ratio for ratio in _LOG_RATIOS)


def bsuite_logged_episodes(max_episode: int) -> np.ndarray:
    """
    :param max_episode: last episode to consider
    :return: the episodes ``<= max_episode`` at which bsuite logs a row, ascending (int array)
    """
    return np.array([episode for episode in range(1, max_episode + 1) if is_bsuite_logged(episode)], dtype=np.int64)


def bsuite_solve_rule(deterministic: bool = True) -> dict[str, float | int]:
    """
    bsuite's solve rule for a Deep Sea variant, as keyword arguments of :func:`episodes_to_solve`.

    :param deterministic: ``deep_sea`` (True) or ``deep_sea_stochastic`` (False)
    :return: ``{"threshold": ..., "min_episode": ...}``: 0.9 from episode 1, or 0.8 from episode 100
    """
    if deterministic:
        return {"threshold": BSUITE_SOLVED_THRESHOLD, "min_episode": 1}
    return {"threshold": BSUITE_STOCHASTIC_THRESHOLD, "min_episode": BSUITE_STOCHASTIC_MIN_EPISODE}


def episodes_to_solve(
    bad_flags: Sequence[bool | int | float] | np.ndarray,
    threshold: float = BSUITE_SOLVED_THRESHOLD,
    num_episodes: int | None = None,
    logged_only: bool = False,
    min_episode: int = 1,
) -> int | None:
    """
    First episode at which the running fraction of bad episodes falls strictly below ``threshold``.

    This is bsuite's ``find_solution`` for one run: the (1-based) episode number, as in bsuite's ``episode`` column.

    :param bad_flags: Per-episode flags in episode order (truthy = bad episode)
    :param threshold: bsuite's ``thresh`` (default 0.9, bsuite's default since Oct 2022)
    :param num_episodes: Only consider the first ``num_episodes`` episodes (bsuite uses 10_000,
        :data:`BSUITE_NUM_EPISODES`); None considers all of them
    :param logged_only: Only look at the episodes bsuite logs (:func:`is_bsuite_logged`), i.e. bsuite's exact
        number; False (default) looks at every episode (never later than bsuite's)
    :param min_episode: Ignore the episodes before this (1-based) one: bsuite's stochastic variant starts at 100
        (:func:`bsuite_solve_rule`); the running fraction still counts every episode from the first
    :return: The 1-based episode number, or None if the run is never solved
    """
    if min_episode < 1:
        raise ValueError(f"min_episode must be a 1-based episode number (>= 1), got {min_episode!r}")
    fraction = bad_episode_fraction(bad_flags)
    if num_episodes is not None:
        fraction = fraction[:num_episodes]
    below_mask = fraction < threshold
    below_mask[: min_episode - 1] = False
    if logged_only:
        logged = np.zeros(fraction.size, dtype=bool)
        logged[bsuite_logged_episodes(fraction.size) - 1] = True
        below_mask &= logged
    below = np.flatnonzero(below_mask)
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


class StopWhenDeepSeaSolved(BaseCallback):
    """
    Stop training once the run meets bsuite's Deep Sea criterion (running bad-episode fraction ``< threshold``).

    After every finished episode (``bad_episode`` in the episode-end ``info`` of :class:`~sb3_bdqn.envs.DeepSea`,
    counted over all envs of the VecEnv in env order), the callback computes ``total_bad_episodes / episodes`` and
    returns False (SB3 then ends ``learn()`` normally; the zoo saves the model and exits 0) at the first episode where
    it is below every threshold in ``thresholds``. Since bsuite's score only looks at the first such episode, it
    cannot change afterwards. A lower threshold is met later, so ``thresholds=(0.9, 0.8)`` (the same as 0.8 alone)
    keeps training until both bsuite's current (0.9) and its former (0.8) solve times are in the Monitor log.

    From the zoo (``hyperparams`` or ``-params``)::

        callback:
          - sb3_bdqn.envs.deep_sea_scoring.StopWhenDeepSeaSolved:
              thresholds: [0.9, 0.8]
              logged_only: True

    :param thresholds: bsuite's ``thresh`` values that must all be met (default: 0.9, bsuite's)
    :param logged_only: Check only at the episodes bsuite logs (:func:`is_bsuite_logged`), so that bsuite's own solve
        time (first logged episode below the threshold) is also in the log
    :param min_episodes: Never stop before this many episodes
    :param verbose: 1 prints the episode at which training stops
    """

    def __init__(
        self,
        thresholds: float | Sequence[float] = BSUITE_SOLVED_THRESHOLD,
        logged_only: bool = False,
        min_episodes: int = 1,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose=verbose)
        self.thresholds = tuple(float(value) for value in np.atleast_1d(np.asarray(thresholds, dtype=np.float64)))
        if not self.thresholds:
            raise ValueError("thresholds must not be empty")
        self.logged_only = logged_only
        self.min_episodes = int(min_episodes)
        #: Finished episodes and bad episodes among them
        self.n_episodes = 0
        self.n_bad = 0
        #: Episode at which training was stopped (None while running)
        self.solved_at: int | None = None

    def _on_step(self) -> bool:
        dones = self.locals.get("dones")
        infos = self.locals.get("infos")
        if dones is None or infos is None:
            return True
        for done, info in zip(dones, infos, strict=True):
            if not done or "bad_episode" not in info:
                continue
            self.n_episodes += 1
            self.n_bad += int(bool(info["bad_episode"]))
            if self._solved():
                self.solved_at = self.n_episodes
                if self.verbose >= 1:
                    print(f"DeepSea solved at episode {self.n_episodes} (bad fraction {self.n_bad / self.n_episodes:.3f})")
                return False
        return True

    def state_dict(self) -> dict[str, int]:
        """:return: the episode counts, which a paused run saves (:mod:`sb3_bdqn.zoo.resume`)"""
        return {"n_episodes": self.n_episodes, "n_bad": self.n_bad}

    def load_state_dict(self, state: dict[str, int]) -> None:
        """:param state: counts from :meth:`state_dict`: a resumed run goes on counting from them"""
        self.n_episodes = int(state["n_episodes"])
        self.n_bad = int(state["n_bad"])

    def _solved(self) -> bool:
        if self.n_episodes < self.min_episodes:
            return False
        if self.logged_only and not is_bsuite_logged(self.n_episodes):
            return False
        fraction = self.n_bad / self.n_episodes
        return all(fraction < threshold for threshold in self.thresholds)
