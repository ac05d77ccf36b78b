"""Diagnostics of Thompson-sampling agents, counted on the device and read only when the logs are written."""

import torch as th


class DisagreementCounter:
    """
    How often the Thompson action differed from the greedy action of the mean (``rollout/thompson_disagreement``).

    The count stays a device tensor between reads, so acting never waits for the device.
    """

    def __init__(self) -> None:
        self.n_differing: th.Tensor | None = None
        self.n_compared = 0

    def add(self, actions: th.Tensor, mean_actions: th.Tensor) -> None:
        """
        :param actions: the Thompson actions, shape (n_envs,)
        :param mean_actions: the mean-greedy actions in the same states, shape (n_envs,)
        """
        differing = (actions != mean_actions).sum()
        self.n_differing = differing if self.n_differing is None else self.n_differing + differing
        self.n_compared += actions.shape[0]

    def pop(self) -> float | None:
        """:return: the fraction of differing actions since the last call (None when none were compared)"""
        if self.n_differing is None:
            return None
        rate = self.n_differing.item() / self.n_compared
        self.n_differing, self.n_compared = None, 0
        return rate
