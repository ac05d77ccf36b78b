"""Models saved by sb3-bdqn 0.1.0 (flat module layout, ``tests/fixtures/legacy_models``) load and predict the same."""

from pathlib import Path

import numpy as np
import pytest
import torch as th
from precision import float32_network_error

from sb3_bdqn import BDQN, DDQN, SU
from sb3_bdqn.bdqn.policies import BDQNPolicy
from sb3_bdqn.common.buffers import TruncationAwareReplayBuffer
from sb3_bdqn.common.torch_layers import MinAtarCNN
from sb3_bdqn.su.policies import SUPolicy

FIXTURES = Path(__file__).parent / "fixtures" / "legacy_models"

CASES = {
    "bdqn_cartpole": (BDQN, BDQNPolicy),
    "bdqn_minatar_cnn": (BDQN, BDQNPolicy),
    "su_deepsea": (SU, SUPolicy),
    "ddqn_cartpole": (DDQN, None),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_legacy_model_loads_and_predicts_the_same(name: str) -> None:
    algo_class, policy_class = CASES[name]
    expected = np.load(FIXTURES / "expected.npz")
    model = algo_class.load(FIXTURES / f"{name}.zip", device="cpu")
    if policy_class is not None:
        assert isinstance(model.policy, policy_class)
    observations = expected[f"{name}/observations"]
    obs_tensor, _ = model.policy.obs_to_tensor(observations)
    with th.no_grad():
        q_values = model.q_net(obs_tensor).numpy()
    reference = expected[f"{name}/q_values"]
    # Both were computed in float32, the reference on another CPU (other kernels, other summation orders): each lies
    # within the float32 rounding bound of the exact values (tests/precision.py), so they differ by at most twice it.
    head = getattr(model.q_net, "blr_head", None)
    head_fan_ins = [head.posterior_mean.shape[-1]] if head is not None else []
    if isinstance(model.policy, SUPolicy):
        head_fan_ins = [model.policy.su_net.reward_features_dim]
    tolerance = 2 * float32_network_error(model.q_net, obs_tensor, head_fan_ins)
    assert (np.abs(q_values - reference) <= tolerance).all()
    # a small fraction of the Q-values themselves, so a model that predicts other values fails
    assert tolerance.max() < 0.1 * np.abs(reference).max()
    actions, _ = model.predict(observations, deterministic=True)
    gaps = np.sort(reference, axis=1)
    clear = gaps[:, -1] - gaps[:, -2] > 2 * tolerance.max(axis=1)
    assert clear.any()
    np.testing.assert_array_equal(actions[clear], expected[f"{name}/actions"][clear])
    # Training goes on from the loaded state (optimizer state included)
    model.set_env(_env_for(name))
    model.learn(64, reset_num_timesteps=False)


def test_legacy_classes_resolve_to_the_new_modules() -> None:
    bdqn = BDQN.load(FIXTURES / "bdqn_cartpole.zip", device="cpu")
    assert bdqn.replay_buffer_class is TruncationAwareReplayBuffer
    cnn = BDQN.load(FIXTURES / "bdqn_minatar_cnn.zip", device="cpu")
    assert cnn.policy_kwargs["features_extractor_class"] is MinAtarCNN
    assert isinstance(cnn.policy.feature_net.features_extractor, MinAtarCNN)


def _env_for(name: str):
    import gymnasium as gym

    if name.startswith("su_deepsea"):
        return gym.make("DeepSea-v0", size=6)
    if name == "bdqn_minatar_cnn":
        from gymnasium import spaces

        class ImageEnv(gym.Env):
            observation_space = spaces.Box(0, 1, (3, 10, 10), dtype=np.uint8)
            action_space = spaces.Discrete(3)

            def reset(self, seed=None, options=None):
                super().reset(seed=seed)
                return self.observation_space.sample(), {}

            def step(self, action):
                return self.observation_space.sample(), float(action == 1), bool(self.np_random.random() < 0.05), False, {}

        return ImageEnv()
    return gym.make("CartPole-v1")
