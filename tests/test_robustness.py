"""Bad data and bad input: non-finite environment data, other algorithms' files, invalid arguments, per-row draws."""

import inspect
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3 import DQN
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.envs import SimpleMultiObsEnv
from stable_baselines3.common.vec_env import DummyVecEnv

import sb3_bdqn
from sb3_bdqn import BDQN, DDQN, SU
from sb3_bdqn.common.finite_data import NonFiniteDataError

LEGACY = Path(__file__).parent / "fixtures" / "legacy_models"
SMALL = {
    BDQN: dict(buffer_size=500, batch_size=16, learning_starts=20, posterior_batch_size=64, policy_kwargs=dict(net_arch=[8])),
    SU: dict(buffer_size=500, batch_size=16, learning_starts=20, policy_kwargs=dict(net_arch=[8], reward_features_dim=4)),
    DDQN: dict(buffer_size=500, batch_size=16, learning_starts=20, policy_kwargs=dict(net_arch=[8])),
}
ALGORITHMS = list(SMALL)


class CorruptedAt(gym.Wrapper):
    """Returns a non-finite value in one field (reward, observation or the terminal observation) at one step."""

    def __init__(self, env: gym.Env, step: int, field: str, value: float = float("nan")) -> None:
        super().__init__(env)
        self.corrupt_step, self.field, self.value, self.steps = step, field, value, 0

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        if self.field == "reset":
            obs = np.full_like(obs, self.value)
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.steps += 1
        if self.steps == self.corrupt_step:
            if self.field == "reward":
                reward = self.value
            elif self.field == "observation":
                obs = obs.copy()
                obs[0] = self.value
            elif self.field == "terminal":
                obs, terminated = obs.copy(), True
                obs[0] = self.value
        return obs, reward, terminated, truncated, info


def two_envs(field: str, step: int = 30, value: float = float("nan")) -> DummyVecEnv:
    """CartPole x 2, the second environment corrupted at its step ``step``."""
    return DummyVecEnv(
        [lambda: gym.make("CartPole-v1"), lambda: CorruptedAt(gym.make("CartPole-v1"), step=step, field=field, value=value)]
    )


def model_state(model) -> dict[str, th.Tensor]:
    return {name: tensor.clone() for name, tensor in model.policy.state_dict().items()}


@pytest.mark.parametrize("algorithm", ALGORITHMS)
@pytest.mark.parametrize(
    ("field", "value", "named"),
    [("reward", float("nan"), "reward"), ("observation", float("inf"), "observation"), ("terminal", float("nan"), "terminal")],
)
def test_non_finite_env_data_is_refused_at_its_step(tmp_path, algorithm, field, value, named):
    """The error names the step, the env and the field; nothing of that step is stored or trained on; saving works."""
    # 2 envs x 30 steps: the corrupt step is the one that brings num_timesteps to 60
    model = algorithm("MlpPolicy", two_envs(field, step=30, value=value), seed=0, train_freq=1, **SMALL[algorithm])
    model.learn(58)  # 29 steps of each env: trained (and BDQN's posterior refreshed) up to the bad step
    before, stored = model_state(model), model.replay_buffer.pos
    with pytest.raises(NonFiniteDataError, match=rf"environment 1 returned a non-finite {named}.* at step 60 "):
        model.learn(100, reset_num_timesteps=False)
    after = model_state(model)
    assert before.keys() == after.keys()
    for name in before:
        assert th.equal(before[name], after[name]), name  # weights and posterior statistics as before the step
    assert model.replay_buffer.pos == stored == 29  # the bad step was not stored
    assert np.isfinite(model.replay_buffer.rewards).all() and np.isfinite(model.replay_buffer.observations).all()
    model.save(tmp_path / "model.zip")
    algorithm.load(tmp_path / "model.zip")


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_non_finite_first_observation_and_dict_observations_are_refused(algorithm):
    env = DummyVecEnv([lambda: CorruptedAt(gym.make("CartPole-v1"), step=0, field="reset")])
    with pytest.raises(NonFiniteDataError, match=r"environment 0 returned a non-finite observation \(from reset\) at step 0"):
        algorithm("MlpPolicy", env, **SMALL[algorithm]).learn(10)

    class NaNImage(gym.Wrapper):
        def step(self, action):
            obs, *rest = self.env.step(action)
            return {**obs, "vec": np.full_like(obs["vec"], np.nan)}, *rest

    dict_env = DummyVecEnv([lambda: NaNImage(SimpleMultiObsEnv(random_start=False))])
    kwargs = {**SMALL[algorithm], "policy_kwargs": dict(net_arch=[8])}
    with pytest.raises(NonFiniteDataError, match=r"non-finite observation\['vec'\] at step 1 "):
        algorithm("MultiInputPolicy", dict_env, **kwargs).learn(10)


@pytest.fixture(scope="module")
def saved_files(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("models")
    files = {}
    for algorithm in (*ALGORITHMS, DQN):
        model = algorithm("MlpPolicy", "CartPole-v1", **(SMALL.get(algorithm) or SMALL[DDQN]))
        model.learn(30)
        files[algorithm.__name__] = folder / f"{algorithm.__name__}.zip"
        model.save(files[algorithm.__name__])
    return files


@pytest.mark.parametrize("loader", ALGORITHMS)
@pytest.mark.parametrize("saver", ["BDQN", "SU", "DDQN"])
def test_another_algorithms_file_is_refused_naming_the_class_that_saved_it(saved_files, loader, saver):
    if loader.__name__ == saver:
        assert type(loader.load(saved_files[saver])) is loader
        return
    with pytest.raises(
        ValueError, match=rf"was saved by sb3_bdqn\.\w+\.\w+\.{saver}, not by {loader.__name__}: load it with {saver}\.load"
    ):
        loader.load(saved_files[saver])


def test_sb3_dqn_files_load_as_dqn_and_are_refused_by_bdqn_and_su(saved_files):
    """SB3's DQN records no class: its policy class names it (DDQN, a DQN, takes its files)."""
    assert type(DDQN.load(saved_files["DQN"])) is DDQN
    for loader in (BDQN, SU):
        with pytest.raises(ValueError, match=r"saved by stable_baselines3\.dqn\.dqn\.DQN \(recognised by its policy class"):
            loader.load(saved_files["DQN"])
    assert type(sb3_bdqn.load(saved_files["DQN"])) is DQN


@pytest.mark.parametrize("saver", ["BDQN", "SU", "DDQN"])
def test_sb3_bdqn_load_picks_the_saving_class(saved_files, saver):
    model = sb3_bdqn.load(saved_files[saver], env=make_vec_env("CartPole-v1", n_envs=1))
    assert type(model).__name__ == saver
    with open(saved_files[saver], "rb") as file:  # an open file, left where it was for SB3's load
        assert type(sb3_bdqn.load(file)).__name__ == saver


def test_files_that_record_no_class_are_checked_by_their_policy():
    """The package's older files record no class: the policy class tells whose they are."""
    with pytest.raises(ValueError, match=r"saved by sb3_bdqn\.su\.su\.SU \(recognised by its policy class"):
        BDQN.load(LEGACY / "su_deepsea.zip")
    with pytest.raises(ValueError, match=r"saved by sb3_bdqn\.bdqn\.bdqn\.BDQN \(recognised by its policy class"):
        SU.load(LEGACY / "bdqn_cartpole.zip")
    assert type(sb3_bdqn.load(LEGACY / "su_deepsea.zip")) is SU


def test_a_subclass_loads_the_files_of_the_class_it_extends(tmp_path, saved_files):
    class MyBDQN(BDQN):
        pass

    assert type(MyBDQN.load(saved_files["BDQN"])) is MyBDQN
    MyBDQN("MlpPolicy", "CartPole-v1", **SMALL[BDQN]).save(tmp_path / "mine.zip")
    assert isinstance(BDQN.load(tmp_path / "mine.zip"), BDQN)


@pytest.mark.parametrize("algorithm", [BDQN, SU])
def test_strict_set_parameters_that_lacks_a_tensor_raises_like_torch(algorithm):
    model = algorithm("MlpPolicy", "CartPole-v1", **SMALL[algorithm])
    params = model.get_parameters()
    last = list(params["policy"])[-1]
    del params["policy"][last]
    with pytest.raises(RuntimeError, match="Missing key"):
        model.set_parameters(params, exact_match=True)


@pytest.mark.parametrize(
    ("algorithm", "setting", "value"),
    [(BDQN, "posterior_target_weights", "sample"), (BDQN, "double_q", False), (SU, "thompson_mean", "posterior")],
)
def test_files_with_retired_settings_load_and_warn_when_they_asked_for_another_behaviour(tmp_path, algorithm, setting, value):
    model = algorithm("MlpPolicy", "CartPole-v1", **SMALL[algorithm])
    setattr(model, setting, value)  # what an older version saved
    model.save(tmp_path / "old.zip")
    with pytest.warns(UserWarning, match=rf"sets {setting}={value!r}, which {algorithm.__name__} no longer offers"):
        loaded = algorithm.load(tmp_path / "old.zip")
    assert setting not in vars(loaded)
    setattr(model, setting, algorithm.retired_settings[setting])  # the behaviour kept: dropped silently
    model.save(tmp_path / "kept.zip")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert setting not in vars(algorithm.load(tmp_path / "kept.zip"))


def numeric_parameters(algorithm: type) -> list[tuple[str, object]]:
    """The constructor parameters whose default is a number (bools excluded), with that default."""
    signature = inspect.signature(algorithm.__init__)
    return [
        (name, parameter.default)
        for name, parameter in signature.parameters.items()
        if isinstance(parameter.default, int | float) and not isinstance(parameter.default, bool)
    ]


@pytest.mark.parametrize(
    ("algorithm", "name", "default"),
    [(algorithm, name, default) for algorithm in ALGORITHMS for name, default in numeric_parameters(algorithm)],
)
def test_every_numeric_argument_refuses_a_string_naming_it(algorithm, name, default):
    """What a YAML file without ``!!float`` gives (``1e-3`` is a string in YAML 1.1): refused, naming the parameter."""
    with pytest.raises(ValueError, match=rf"^{name} must be .*got the string '{default}'"):
        algorithm("MlpPolicy", "CartPole-v1", **{name: str(default)})


def test_numeric_parameter_lists_are_complete():
    assert {name for name, _ in numeric_parameters(BDQN)} >= {
        "learning_rate", "buffer_size", "learning_starts", "batch_size", "tau", "gamma", "gradient_steps", "n_steps",
        "target_update_interval", "sample_interval", "posterior_update_interval", "posterior_batch_size",
        "prior_variance", "noise_variance", "covariance_scale", "max_grad_norm", "stats_window_size", "verbose",
    }  # fmt: skip
    assert {"n_policy_samples", "policy_noise_scale", "posterior_decay"} <= {name for name, _ in numeric_parameters(SU)}
    assert {"exploration_fraction", "exploration_final_eps"} <= {name for name, _ in numeric_parameters(DDQN)}


@pytest.mark.parametrize("algorithm", ALGORITHMS)
@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (dict(buffer_size=0), "buffer_size must be an integer >= 1, got 0"),
        (dict(buffer_size=-5), "buffer_size must be an integer >= 1, got -5"),
        (dict(buffer_size=1e5), "buffer_size must be an integer >= 1, got 100000.0"),
        (dict(batch_size=0), "batch_size must be an integer >= 1"),
        (dict(learning_starts=-1), "learning_starts must be an integer >= 0"),
        (dict(gamma=1.5), r"gamma must be a number in \[0, 1\], got 1.5"),
        (dict(tau=-0.1), r"tau must be a number in \[0, 1\]"),
        (dict(learning_rate=-1e-3), "learning_rate must be a finite number > 0"),
        (dict(learning_rate=float("nan")), "learning_rate must be a finite number > 0, got nan"),
        (dict(train_freq=0), "train_freq must be an integer >= 1"),
        (dict(train_freq=(4, "steps")), r"train_freq's unit must be one of \['step', 'episode'\], got 'steps'"),
        (dict(gradient_steps=-2), "gradient_steps must be an integer >= 0 or -1, got -2"),
        (dict(target_update_interval=0), "target_update_interval must be an integer >= 1"),
        (dict(max_grad_norm=-1.0), "max_grad_norm must be a finite number > 0"),
        (dict(seed=-1), "seed must be an integer >= 0"),
        (dict(verbose=-1), "verbose must be an integer >= 0"),
    ],
)
def test_bad_shared_arguments_are_refused_early(algorithm, kwargs, message):
    with pytest.raises(ValueError, match=message):
        algorithm("MlpPolicy", "CartPole-v1", **kwargs)


@pytest.mark.parametrize(
    ("algorithm", "kwargs", "message"),
    [
        (BDQN, dict(prior_variance="1e-3"), r"prior_variance must be a finite number > 0, got the string '1e-3' \(in YAML"),
        (BDQN, dict(prior_variance=0.0), "prior_variance must be a finite number > 0"),
        (BDQN, dict(covariance_scale=-1.0), "covariance_scale must be a finite number >= 0"),
        (BDQN, dict(sample_interval=0), "sample_interval must be an integer >= 1"),
        (BDQN, dict(posterior_batch_size=1.5), "posterior_batch_size must be an integer >= 1"),
        (SU, dict(noise_variance="1"), "noise_variance must be a finite number > 0, got the string '1'"),
        (SU, dict(posterior_decay=1.0), r"posterior_decay must be a number in \[0, 1\)"),
        (SU, dict(n_policy_samples=0), "n_policy_samples must be an integer >= 1"),
        (SU, dict(max_grad_norm=None), None),
        (DDQN, dict(exploration_final_eps=2.0), r"exploration_final_eps must be a number in \[0, 1\]"),
        (DDQN, dict(max_grad_norm=None), "max_grad_norm must be a finite number > 0, got None"),
    ],
)
def test_bad_algorithm_arguments_are_refused_early(algorithm, kwargs, message):
    if message is None:
        algorithm("MlpPolicy", "CartPole-v1", **kwargs)  # accepted: no clipping
        return
    with pytest.raises(ValueError, match=message):
        algorithm("MlpPolicy", "CartPole-v1", **kwargs)


class ActionIsObservation(gym.Env):
    """One-hot observation of which action pays; the policies' Q-values are set by hand in the test."""

    observation_space = spaces.Box(0.0, 1.0, (3,), np.float32)
    action_space = spaces.Discrete(3)

    def reset(self, *, seed=None, options=None):
        return np.ones(3, np.float32), {}

    def step(self, action):
        return np.ones(3, np.float32), 0.0, False, False, {}


def test_bdqn_predict_acts_on_each_rows_own_draw():
    env = make_vec_env(ActionIsObservation, n_envs=3)
    model = BDQN("MlpPolicy", env, policy_kwargs=dict(net_arch=[]), **{"buffer_size": 100})  # phi = the observation
    head = model.policy.blr_head
    # phi = (1, 1, 1): Q_a = sum of W[a]. Draw i pays only action i; the posterior mean only action 2.
    head.thompson_weights.zero_()
    for env_index in range(3):
        head.thompson_weights[env_index, env_index] = 1.0
    head.posterior_mean.zero_()
    head.posterior_mean[2] = 1.0
    obs = np.ones((3, 3), np.float32)
    assert model.predict(obs, deterministic=False)[0].tolist() == [0, 1, 2]
    assert model.predict(obs[:1], deterministic=False)[0].tolist() == [0]  # one row: env 0's draw
    assert model.predict(obs[:2], deterministic=False)[0].tolist() == [0, 0]  # rows != n_envs: env 0's draw
    assert model.predict(obs, deterministic=True)[0].tolist() == [2, 2, 2]


def test_su_predict_acts_on_each_rows_own_draw():
    env = make_vec_env(ActionIsObservation, n_envs=3)
    model = SU("MlpPolicy", env, buffer_size=100, policy_kwargs=dict(net_arch=[], reward_features_dim=3, psi_init=None))
    su_net = model.policy.su_net
    with th.no_grad():
        # psi(s, a) = e_a for the all-ones observation (row a * d + j of psi's weight gives psi(s, a)_j)
        su_net.psi_net.weight.zero_()
        for action in range(3):
            su_net.psi_net.weight[action * 3 + action] = 1.0 / 3
        su_net.reward_weights.copy_(th.tensor([0.0, 0.0, 1.0]))
    posterior = model.policy.posterior
    posterior.thompson_noise.copy_(10 * th.eye(3) - th.tensor([0.0, 0.0, 1.0]))  # env i's draw: w + eps_i = 10 e_i
    obs = np.ones((3, 3), np.float32)
    assert model.predict(obs, deterministic=False)[0].tolist() == [0, 1, 2]
    assert model.predict(obs[:1], deterministic=False)[0].tolist() == [0]
    assert model.predict(obs[:2], deterministic=False)[0].tolist() == [0, 0]
    assert model.predict(obs, deterministic=True)[0].tolist() == [2, 2, 2]


def test_predict_uses_the_draws_of_learn():
    """predict on n_envs rows acts on the draws learn acts on, row i on environment i's."""
    model = BDQN("MlpPolicy", make_vec_env("CartPole-v1", n_envs=2), seed=0, **SMALL[BDQN])
    model.learn(100)
    head = model.policy.blr_head
    head.thompson_weights[1] = -head.thompson_weights[0]  # env 1's draw prefers the other action everywhere
    obs = model.get_env().reset()
    with th.no_grad():
        features = model.feature_net(model.policy.obs_to_tensor(obs)[0])
    expected = [int((features[i] @ model.policy.blr_head.thompson_weights[i].T).argmax()) for i in range(2)]
    assert expected[0] != expected[1]  # so that acting on env 0's draw for both rows would fail
    assert model.predict(obs, deterministic=False)[0].tolist() == expected
