"""Denormal flushing around gradient steps (sb3_bdqn.common.numerics): on during BDQN's steps on CPU, restored after."""

import pytest
import torch as th
from stable_baselines3.common.envs import IdentityEnv

from sb3_bdqn import BDQN
from sb3_bdqn.common.numerics import flush_denormal_enabled, flushed_denormals

if not th.set_flush_denormal(False):
    pytest.skip("this CPU cannot flush denormals (torch.set_flush_denormal is x86-only)", allow_module_level=True)


def test_context_sets_and_restores_the_mode():
    assert not flush_denormal_enabled()
    with flushed_denormals(th.device("cpu")):
        assert flush_denormal_enabled()
        assert float(th.full((1,), th.finfo(th.float32).tiny) / 4) == 0.0
    assert not flush_denormal_enabled()
    assert float(th.full((1,), th.finfo(th.float32).tiny) / 4) > 0.0
    # a caller who flushes already keeps flushing; other devices leave the host's mode alone
    th.set_flush_denormal(True)
    try:
        with flushed_denormals(th.device("cpu")):
            pass
        assert flush_denormal_enabled()
    finally:
        th.set_flush_denormal(False)
    with flushed_denormals(th.device("cuda")):
        assert not flush_denormal_enabled()


def test_bdqn_gradient_steps_flush_denormals():
    model = BDQN("MlpPolicy", IdentityEnv(3), learning_starts=20, batch_size=8, train_freq=1, seed=0)
    modes = []
    step = model.policy.optimizer.step

    def recording_step(*args, **kwargs):
        modes.append(flush_denormal_enabled())
        return step(*args, **kwargs)

    model.policy.optimizer.step = recording_step  # type: ignore[method-assign]
    model.learn(40)
    assert modes and all(modes)
    assert not flush_denormal_enabled()
