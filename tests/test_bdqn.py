"""End-to-end behaviour of the BDQN algorithm: runs, schedules, predict, save/load, seeding, bad input."""

from copy import deepcopy

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from precision import U32, U64, float32_network_error, gamma, posterior_error
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.envs import FakeImageEnv, IdentityEnv, SimpleMultiObsEnv
from stable_baselines3.common.logger import KVWriter, Logger
from stable_baselines3.common.torch_layers import NatureCNN
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_bdqn import BDQN
from sb3_bdqn.bdqn import CnnPolicy, MlpPolicy, MultiInputPolicy
from sb3_bdqn.bdqn.policies import BDQNPolicy, BLRQNetwork
from sb3_bdqn.common import blr

SMALL = dict(
    learning_starts=50,
    buffer_size=2_000,
    batch_size=16,
    target_update_interval=100,
    sample_interval=40,
    posterior_update_interval=150,
    posterior_batch_size=500,
    policy_kwargs=dict(net_arch=[16], optimizer_class=th.optim.Adam),
    learning_rate=1e-3,
)


def small_model(env="CartPole-v1", **kwargs) -> BDQN:
    return BDQN("MlpPolicy", env, **{**SMALL, **kwargs})


def expected_refreshes(steps: int, learning_starts: int = 50, interval: int = 150) -> int:
    """Posterior refreshes in ``steps`` steps: warm-up at 50, 100 (doubling below T_bayes = 150), then every 150."""
    warmup = [step for step in (learning_starts * 2**k for k in range(20)) if step < interval]
    return sum(step <= steps for step in warmup) + steps // interval


def test_public_api():
    assert BDQN.policy_aliases == {"MlpPolicy": MlpPolicy, "CnnPolicy": CnnPolicy, "MultiInputPolicy": MultiInputPolicy}
    model = BDQN("MlpPolicy", "CartPole-v1")
    # paper defaults (Sec. VI)
    assert (model.target_update_interval, model.sample_interval) == (10_000, 1_000)
    assert (model.posterior_update_interval, model.posterior_batch_size) == (100_000, 100_000)
    assert (model.prior_variance, model.noise_variance, model.gamma, model.batch_size) == (0.001, 1.0, 0.99, 32)
    assert model.train_freq.frequency == 4 and model.buffer_size == 1_000_000 and model.learning_rate == 0.0025
    optimizer = model.policy.optimizer
    assert isinstance(optimizer, th.optim.RMSprop)
    assert optimizer.defaults["momentum"] == 0.95 and optimizer.defaults["alpha"] == 0.95
    # the optimizer trains the torso only; the BLR head holds buffers, no parameters
    assert list(model.policy.blr_head.parameters()) == []
    assert {id(p) for group in optimizer.param_groups for p in group["params"]} == {
        id(p) for p in model.policy.feature_net.parameters()
    }


def greedy_candidates(features: th.Tensor, weights: th.Tensor) -> set[int]:
    """
    The actions that can be the argmax of ``weights @ features`` computed in float32: those within the rounding bound
    of a d-term dot product (``gamma_d |W| |phi|``) of the best, from the exact float64 product.

    :param features: phi(x) of one observation, shape (d,)
    :param weights: (|A|, d)
    """
    phi, w = features.double(), weights.double()
    q = w @ phi
    error = gamma(w.shape[1], U32) * (w.abs() @ phi.abs())
    return set(th.nonzero(q + error >= (q - error).max()).reshape(-1).tolist())


def test_mlp_cartpole_runs_and_logs():
    """
    ``rollout/thompson_disagreement`` of each dump is the share of the compared acting steps since the previous dump
    (every ``disagreement_every``-th) whose Thompson action differs from the posterior mean's greedy action, both
    recomputed here from the policy on the observation acted on; some differ and some agree.
    """
    dumps: list[dict] = []

    class Capture(KVWriter):
        """What the logger writes at each dump."""

        def write(self, key_values: dict, key_excluded: dict, step: int = 0) -> None:
            dumps.append(dict(key_values))

    model = small_model(seed=0)
    model.set_logger(Logger(None, [Capture()]))
    # compared steps since the last dump: how many, how many surely differ, how many rounding leaves undecided
    window = dict(compared=0, differing=0, undecided=0)
    expected: list[dict[str, int]] = []
    n_acting = 0
    sample_action, dump_logs = model._sample_action, model.dump_logs

    def recording_sample_action(learning_starts: int, action_noise=None, n_envs: int = 1) -> tuple[np.ndarray, np.ndarray]:
        nonlocal n_acting
        head = model.policy.blr_head
        acting = model.num_timesteps >= learning_starts
        obs, draw, mean = model._last_obs.copy(), head.thompson_weights[0].clone(), head.posterior_mean.clone()
        action, buffer_action = sample_action(learning_starts, action_noise, n_envs)
        if acting:
            n_acting += 1
            with th.no_grad():
                features = model.policy.feature_net(th.as_tensor(obs))[0]
            thompson, greedy = greedy_candidates(features, draw), greedy_candidates(features, mean)
            assert int(action[0]) in thompson
            if n_acting % model.disagreement_every == 0:
                window["compared"] += 1
                if thompson.isdisjoint(greedy):
                    window["differing"] += 1
                elif len(thompson | greedy) > 1:
                    window["undecided"] += 1
        return action, buffer_action

    def recording_dump_logs() -> None:
        expected.append(dict(window))
        window.update(compared=0, differing=0, undecided=0)
        dump_logs()

    model._sample_action = recording_sample_action  # type: ignore[method-assign]
    model.dump_logs = recording_dump_logs  # type: ignore[method-assign]
    model.learn(600, log_interval=1)
    assert any("train/loss" in logs for logs in dumps)
    assert len(dumps) == len(expected)
    # Read from the device once per dump: no rate for a dump without compared steps (the random warm-up)
    for logs, counts in zip(dumps, expected, strict=True):
        rate = logs.get("rollout/thompson_disagreement")
        if counts["compared"] == 0:
            assert rate is None
        else:
            low, high = counts["differing"], counts["differing"] + counts["undecided"]
            assert low / counts["compared"] <= rate <= high / counts["compared"]
    compared = sum(counts["compared"] for counts in expected)
    differing = sum(counts["differing"] for counts in expected)
    agreeing = compared - differing - sum(counts["undecided"] for counts in expected)
    assert differing > 0 and agreeing > 0
    assert model.n_posterior_updates == expected_refreshes(600)
    assert model.n_posterior_failures == 0


def test_cnn_fake_images():
    env = FakeImageEnv(screen_height=40, screen_width=40, n_channels=1, discrete=True)
    model = BDQN(
        "CnnPolicy",
        env,
        **{**SMALL, "policy_kwargs": dict(features_extractor_kwargs=dict(features_dim=32))},
        optimize_memory_usage=True,
        replay_buffer_kwargs=dict(handle_timeout_termination=False),
    )
    assert isinstance(model.policy.feature_net.features_extractor, NatureCNN)
    assert model.policy.blr_head.features_dim == 32
    model.learn(300)
    assert model.n_posterior_updates == expected_refreshes(300)


def layer_structure(network: th.nn.Module) -> list[tuple]:
    """The leaf modules of ``network`` in order, as (kind, sizes...), leaving out identities."""
    described = []
    for module in network.modules():
        if list(module.children()) or isinstance(module, th.nn.Identity):
            continue
        if isinstance(module, th.nn.Conv2d):
            described.append(
                ("conv", module.in_channels, module.out_channels, module.kernel_size, module.stride, module.padding)
            )
        elif isinstance(module, th.nn.Linear):
            described.append(("linear", module.in_features, module.out_features, module.bias is not None))
        else:
            described.append((type(module).__name__,))
    return described


def test_cnn_policy_is_the_papers_network():
    """
    CnnPolicy's torso is the Nature CNN of the paper (conv 32 8x8 stride 4, 64 4x4 stride 2, 64 3x3 stride 1, linear
    to 512, ReLU after each) and nothing more: phi(x) is its output, and the BLR head regresses Q on it, d = 512 per
    action, with no layer in between.
    """
    env = FakeImageEnv(screen_height=84, screen_width=84, n_channels=4, discrete=True)
    model = BDQN("CnnPolicy", env, buffer_size=10)
    nature_cnn = [
        ("conv", 4, 32, (8, 8), (4, 4), (0, 0)),
        ("ReLU",),
        ("conv", 32, 64, (4, 4), (2, 2), (0, 0)),
        ("ReLU",),
        ("conv", 64, 64, (3, 3), (1, 1), (0, 0)),
        ("ReLU",),
        ("Flatten",),
        ("linear", 64 * 7 * 7, 512, True),
        ("ReLU",),
    ]
    policy = model.policy
    assert layer_structure(policy.feature_net) == layer_structure(policy.feature_net_target) == nature_cnn
    # only these layers train
    trained = {id(p) for group in policy.optimizer.param_groups for p in group["params"]}
    assert trained == {id(p) for p in policy.feature_net.parameters()}
    assert sum(p.numel() for p in policy.feature_net.parameters()) == (
        (4 * 8 * 8 + 1) * 32 + (32 * 4 * 4 + 1) * 64 + (64 * 3 * 3 + 1) * 64 + (3136 + 1) * 512
    )
    # phi(x) is those layers applied in turn to the scaled image, nothing else
    obs = th.as_tensor(np.stack([env.observation_space.sample() for _ in range(2)])).permute(0, 3, 1, 2)
    with th.no_grad():
        phi = policy.feature_net(obs)
        layers = [m for m in policy.feature_net.modules() if not list(m.children())]
        expected = obs.float() / 255.0
        for layer in layers:
            expected = layer(expected)
        q_values = policy.q_net(obs)
    assert phi.shape == (2, 512) and th.equal(phi, expected)
    # the BLR: one weight vector of d = 512 per action, Q(x, a) = w_a^T phi(x)
    head, n_actions = policy.blr_head, int(env.action_space.n)
    assert policy.feature_net.phi_dim == head.features_dim == 512
    assert head.posterior_mean.shape == (n_actions, 512) and head.thompson_weights.shape == (1, n_actions, 512)
    assert head.precision_cholesky.shape == (n_actions, 512, 512)
    mean = head.posterior_mean.double()
    exact = phi.double() @ mean.T
    bound = gamma(512, U32) * phi.double().abs() @ mean.abs().T
    assert ((q_values.double() - exact).abs() <= bound).all()


def test_multi_input_dict_env():
    model = BDQN("MultiInputPolicy", SimpleMultiObsEnv(random_start=False), **SMALL)
    model.learn(300)
    assert model.n_posterior_updates == expected_refreshes(300)


def test_each_env_acts_with_its_own_draw():
    env = make_vec_env("CartPole-v1", n_envs=2, seed=0)
    model = BDQN("MlpPolicy", env, **SMALL, seed=0)
    head = model.policy.blr_head
    assert head.thompson_weights.shape == (2, 2, 16)
    assert not th.allclose(head.thompson_weights[0], head.thompson_weights[1])
    # acting in the rollout: env i is scored with draw i
    model.num_timesteps = SMALL["learning_starts"]  # past the random warm-up
    model._last_obs = np.random.default_rng(0).normal(size=(2, 4)).astype(np.float32)
    features = model.policy.feature_net(th.as_tensor(model._last_obs))
    expected = [int((features[i] @ head.thompson_weights[i].T).argmax()) for i in range(2)]
    assert model._sample_action(SMALL["learning_starts"], n_envs=2)[0].tolist() == expected
    # predict() has no notion of environments: every row acts on the first draw, whatever the batch size
    for batch in (2, 3):
        obs = th.randn(batch, 4)
        first_draw = (model.policy.feature_net(obs) @ head.thompson_weights[0].T).argmax(dim=1)
        assert model.predict(obs.numpy(), deterministic=False)[0].tolist() == first_draw.tolist()
    model.num_timesteps = 0
    model.learn(400)
    # with 2 envs each step is 2 transitions: schedules follow num_timesteps
    assert model.num_timesteps == 400
    assert model.n_thompson_resamples == 400 // SMALL["sample_interval"]
    assert model.n_posterior_updates == expected_refreshes(400)


def test_resample_on_episode_end():
    env = make_vec_env("CartPole-v1", n_envs=2, seed=0)
    model = BDQN("MlpPolicy", env, **{**SMALL, "sample_interval": 10**6}, resample_on_episode_end=True, seed=0)
    before = model.policy.blr_head.thompson_weights.clone()

    class Watch(BaseCallback):
        changed: list[np.ndarray] = []  # noqa: RUF012

        def _on_step(self) -> bool:
            nonlocal before
            now = self.model.policy.blr_head.thompson_weights
            changed = (now != before).flatten(1).any(dim=1).numpy()
            if changed.any():
                # only the envs whose episode just ended were redrawn
                assert np.array_equal(changed, self.locals["dones"]), (changed, self.locals["dones"])
                self.changed.append(changed)
            before = now.clone()
            return True

    # posterior refreshes (warm-up at 50 and 100, then at 150 and 300) leave the draws to the episode ends too
    model.learn(300, callback=Watch())
    assert len(Watch.changed) > 0 and model.n_posterior_updates == 4


def schedule_counts(model: BDQN) -> tuple[int, int]:
    return model.n_thompson_resamples, model.n_posterior_updates


def test_schedules_continue_across_learn_calls_and_save_load(tmp_path):
    one_go = small_model(seed=1)
    one_go.learn(960)
    assert schedule_counts(one_go) == (960 // 40, expected_refreshes(960))

    split = small_model(seed=1)
    split.learn(480)
    assert schedule_counts(split) == (480 // 40, expected_refreshes(480))
    split.learn(480, reset_num_timesteps=False)
    assert split.num_timesteps == 960
    assert schedule_counts(split) == schedule_counts(one_go)

    resumed = small_model(seed=1)
    resumed.learn(480)
    resumed.save(tmp_path / "half.zip")
    loaded = BDQN.load(tmp_path / "half.zip", env=resumed.get_env())
    assert schedule_counts(loaded) == (480 // 40, expected_refreshes(480))
    loaded.learn(480, reset_num_timesteps=False)
    assert schedule_counts(loaded) == schedule_counts(one_go)


def test_predict_semantics():
    model = BDQN("MlpPolicy", IdentityEnv(5), policy_kwargs=dict(net_arch=[8]), seed=0)
    head = model.policy.blr_head
    obs = np.array([0, 1, 2, 3, 4])
    features = model.policy.feature_net(model.policy.obs_to_tensor(obs)[0])
    # make the mean prefer action 0 everywhere and the Thompson draw action 4
    mean = th.zeros(5, 8)
    mean[0] = 1.0
    sample = th.zeros(1, 5, 8)
    sample[0, 4] = 1.0
    head.posterior_mean.copy_(mean)
    head.thompson_weights.copy_(sample)
    assert (features.sum(dim=1) > 0).all()  # the check below needs non-zero features
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], 0)
    np.testing.assert_array_equal(model.predict(obs, deterministic=False)[0], 4)
    # no epsilon-greedy: stochastic predictions are a fixed function of the current draw
    for _ in range(24):
        np.testing.assert_array_equal(model.predict(obs, deterministic=False)[0], 4)
    # resampling from a posterior concentrated on the mean gives the mean's action
    head.precision_cholesky.copy_(head.precision_cholesky * 1e6)
    model.resample_weights()
    np.testing.assert_array_equal(model.predict(obs, deterministic=False)[0], 0)


def test_posterior_update_follows_equation_5_and_9():
    """
    The refreshed posterior is Eq. 5's closed form on the batch's features and Eq. 9's targets, within the rounding
    bounds of tests/precision.py (any CPU, any kernel): the reference computes the features in float32 as the update
    does, so the two may differ by twice the float32 error bound of each; the targets' float32 algebra, the float64
    statistics and factorisation and the float32 store of the mean add their own bounds.
    """
    model = small_model(seed=3)
    model.learn(200)
    head = model.policy.blr_head
    # freeze the replay batch so the reference sees the same transitions
    batch = model.replay_buffer.sample(120)
    model.replay_buffer.sample = lambda n, env=None: batch  # type: ignore[method-assign]
    model.posterior_batch_size = 120
    d = head.features_dim
    rewards, not_done = batch.rewards.double().numpy().ravel(), 1 - batch.dones.double().numpy().ravel()

    def features(network: th.nn.Module, obs: th.Tensor) -> tuple[np.ndarray, np.ndarray]:
        return network(obs).double().numpy(), 2 * float32_network_error(network, obs)

    def regression_targets(selection: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Eq. 9 with a_hat = argmax of selection (n, |A|), and a bound on the update's float32 rounding of it."""
        target_weights = head.posterior_mean.double().numpy()[selection.argmax(axis=1)]  # W_target[a_hat], (n, d)
        value = (target_phi * target_weights).sum(axis=1)
        value_errors = (target_phi_errors * np.abs(target_weights)).sum(axis=1)
        value_errors += gamma(d, U32) * (np.abs(target_phi) * np.abs(target_weights)).sum(axis=1)
        targets = rewards + not_done * model.gamma * value
        # r + gamma (1 - d) v in float32: the propagated error of v, three roundings of the product and sum
        return targets, not_done * model.gamma * value_errors + gamma(3, U32) * (np.abs(rewards) + np.abs(targets))

    with th.no_grad():
        phi, phi_errors = features(model.feature_net, batch.observations)
        next_phi, next_phi_errors = features(model.feature_net, batch.next_observations)
        target_phi, target_phi_errors = features(model.feature_net_target, batch.next_observations)
    # a_hat: argmax of the current draw at x' (Eq. 9); where it matters (x' not terminal), clear of the rounding
    draw = head.thompson_weights[0].double().numpy()
    next_q = next_phi @ draw.T
    next_q_errors = next_phi_errors @ np.abs(draw).T + gamma(d, U32) * np.abs(next_phi) @ np.abs(draw).T
    ordered = np.sort(next_q, axis=1)
    clear = ordered[:, -1] - ordered[:, -2] > 2 * next_q_errors.max(axis=1)
    assert clear[not_done == 1].all(), "a near tie in a_hat"
    targets, target_errors = regression_targets(next_q)
    # a wrong a_hat (from the mean, not the draw: online DDQN's selection) changes the targets of some rows
    wrong_targets, _ = regression_targets(next_phi @ head.posterior_mean.double().numpy().T)
    assert (np.abs(wrong_targets - targets) > target_errors).sum() >= 3
    actions = batch.actions.numpy().ravel()
    model.update_posterior()
    detected = 0
    for action in range(2):
        rows = actions == action
        args = (phi[rows], phi_errors[rows])
        variances = (model.prior_variance, model.noise_variance)
        precision, mean, precision_error, mean_error = posterior_error(
            *args, targets[rows], *variances, target_errors=target_errors[rows]
        )
        mean_error += U32 * np.abs(mean)  # the mean is stored in float32
        chol = head.precision_cholesky[action].double().numpy()
        assert (np.abs(head.posterior_mean[action].double().numpy() - mean) <= mean_error).all()
        assert (np.abs(chol @ chol.T - precision) <= precision_error).all()
        # the bounds are tight enough to tell that wrong a_hat's posterior from this one, for both actions
        detected += int((np.abs(posterior_error(*args, wrong_targets[rows], *variances)[1] - mean) > mean_error).any())
    assert detected == 2
    # W_target is the posterior mean
    assert head.target_weights is head.posterior_mean
    assert model.logger.name_to_value["posterior/batch_size"] == 120
    assert model.logger.name_to_value["posterior/predictive_std"] > 0
    # a fixed noise variance is used as given; the residuals' variance is logged beside it
    assert model.logger.name_to_value["posterior/noise_variance"] == model.noise_variance
    assert model.logger.name_to_value["posterior/residual_variance"] > 0
    # prior share: tr(I / s_p^2) / tr(precision), the largest over actions; the data trace within the feature bound
    prior_trace = d / model.prior_variance
    shares, share_errors = [], []
    for action in range(2):
        rows = actions == action
        data_trace = np.square(phi[rows]).sum() / model.noise_variance
        trace_error = (2 * np.abs(phi[rows]) * phi_errors[rows] + phi_errors[rows] ** 2).sum() / model.noise_variance
        trace_error += 2 * gamma(int(rows.sum()) * d, U64) * data_trace
        shares.append(prior_trace / (prior_trace + data_trace))
        share_errors.append(prior_trace * trace_error / (prior_trace + data_trace - trace_error) ** 2)
    assert abs(model.logger.name_to_value["posterior/prior_share"] - max(shares)) <= max(share_errors) + gamma(4, U64)


def test_gradient_reaches_torso_only():
    model = small_model(seed=0, learning_starts=10**6)
    model.learn(200)  # fill the buffer, no training yet
    head_state = deepcopy(model.policy.blr_head.state_dict())
    torso_state = deepcopy(model.feature_net.state_dict())
    model.train(gradient_steps=5, batch_size=16)
    for key, value in model.policy.blr_head.state_dict().items():
        assert th.equal(value, head_state[key])
    assert any(not th.equal(value, torso_state[key]) for key, value in model.feature_net.state_dict().items())


def test_non_finite_features_are_refused_and_keep_the_previous_posterior():
    model = small_model(seed=0)
    model.learn(200)
    head = model.policy.blr_head
    before = deepcopy(head.state_dict())
    with th.no_grad():
        next(model.feature_net.parameters()).fill_(float("nan"))
    with pytest.raises(blr.NonFiniteStatisticsError, match="at step 200: posterior refresh refused"):
        model.update_posterior()
    for key, value in head.state_dict().items():
        assert th.equal(value, before[key]), key


def test_a_factorisation_failure_keeps_the_previous_posterior(monkeypatch):
    """Finite statistics that no jitter can factorise: the previous posterior stays, warned about and counted."""
    model = small_model(seed=0)
    model.learn(200)
    head = model.policy.blr_head
    before = deepcopy(head.state_dict())

    def failing(*args, **kwargs):
        raise th.linalg.LinAlgError("not positive definite")

    monkeypatch.setattr(blr, "posterior", failing)
    with pytest.warns(UserWarning, match="posterior update skipped, previous posterior kept"):
        model.update_posterior()
    assert model.n_posterior_failures == 1
    for key, value in head.state_dict().items():
        assert th.equal(value, before[key]), key


def test_seed_reproducibility():
    runs = []
    for _ in range(2):
        model = small_model(seed=42)
        model.learn(500)
        runs.append(deepcopy(model.policy.state_dict()))
    for key in runs[0]:
        assert th.equal(runs[0][key], runs[1][key]), key
    other = small_model(seed=43)
    other.learn(500)
    assert not th.equal(other.policy.blr_head.posterior_mean, runs[0]["blr_head.posterior_mean"])


def test_save_load_random_parameters(tmp_path):
    """SB3's test_save_load: overwrite every stored tensor with random values, save, reload."""
    env = DummyVecEnv([lambda: gym.make("CartPole-v1")])
    model = BDQN("MlpPolicy", env, **SMALL)
    model.learn(300)
    env.reset()
    observations = np.concatenate([env.step([env.action_space.sample()])[0] for _ in range(10)], axis=0)
    original = deepcopy(model.get_parameters())
    random_params = {
        name: params if "optim" in name else {key: th.rand_like(value) for key, value in params.items()}
        for name, params in original.items()
    }
    model.set_parameters(random_params, exact_match=True)
    params = model.get_parameters()
    for name in original:
        for key in original[name]:
            if "optim" not in name:
                assert not th.allclose(original[name][key], params[name][key]), key
    selected, _ = model.predict(observations, deterministic=True)
    stochastic, _ = model.predict(observations, deterministic=False)
    model.save(tmp_path / "model.zip")
    devices = ["cpu"] + (["cuda"] if th.cuda.is_available() else [])
    for device in devices:
        loaded = BDQN.load(tmp_path / "model.zip", env=env, device=device)
        assert loaded.policy.device.type == device
        new = loaded.get_parameters()
        for key in params["policy"]:
            assert th.equal(params["policy"][key], new["policy"][key].cpu()), key
            assert params["policy"][key].dtype == new["policy"][key].dtype
        np.testing.assert_array_equal(loaded.predict(observations, deterministic=True)[0], selected)
        np.testing.assert_array_equal(loaded.predict(observations, deterministic=False)[0], stochastic)
        loaded.learn(300)


def test_load_with_other_number_of_envs(tmp_path):
    model = small_model(seed=0)
    model.learn(100)
    model.save(tmp_path / "one.zip")
    loaded = BDQN.load(tmp_path / "one.zip", env=make_vec_env("CartPole-v1", n_envs=3))
    loaded.learn(150)
    assert loaded.policy.blr_head.thompson_weights.shape[0] == 3


def test_policy_save_load(tmp_path):
    model = small_model(seed=0)
    model.learn(200)
    model.policy.save(tmp_path / "policy.pth")
    policy = BDQNPolicy.load(tmp_path / "policy.pth")
    obs = np.random.default_rng(0).normal(size=(7, 4)).astype(np.float32)
    np.testing.assert_array_equal(policy.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(prior_variance=0.0), "prior_variance"),
        (dict(prior_variance=float("nan")), "prior_variance"),
        (dict(noise_variance=-1.0), "noise_variance"),
        (dict(noise_variance="automatic"), "noise_variance.*'auto'"),
        (dict(noise_variance="auto_0"), "noise_variance"),
        (dict(noise_variance="auto_x"), "noise_variance"),
        (dict(noise_variance=None), "noise_variance"),
        (dict(covariance_scale=-0.1), "covariance_scale"),
        (dict(sample_interval=0), "sample_interval"),
        (dict(posterior_update_interval=-5), "posterior_update_interval"),
        (dict(posterior_batch_size=0), "posterior_batch_size"),
        (dict(posterior_batch_size=10.5), "posterior_batch_size"),
        (dict(batch_size=0), "batch_size"),
        (dict(target_update_interval=0), "target_update_interval"),
        (dict(loss_weights="max"), "loss_weights"),
        (dict(loss="l1"), "loss"),
        (dict(policy_kwargs=dict(net_arch=[16, 0])), "feature size"),
        (dict(policy_kwargs=dict(prior_scale=-1.0)), "prior_scale"),
        (dict(policy_kwargs=dict(prior_scale=float("nan"))), "prior_scale"),
        (dict(policy_kwargs=dict(prior_scale=1.0, net_arch=[])), "prior_scale.*parameters"),
    ],
)
def test_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        BDQN("MlpPolicy", "CartPole-v1", **kwargs)


class NoisyBandit(gym.Env):
    """One-step episodes from one observation; action a pays ``[0.5, -0.5][a]`` plus N(0, 0.3^2) noise."""

    observation_space = gym.spaces.Box(0.0, 1.0, (2,), np.float32)
    action_space = gym.spaces.Discrete(2)
    noise_std = 0.3

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        return np.array([1.0, 0.5], np.float32), {}

    def step(self, action):
        reward = [0.5, -0.5][int(action)] + self.noise_std * self.np_random.standard_normal()
        return np.array([1.0, 0.5], np.float32), float(reward), True, False, {}


def test_noise_variance_auto_estimates_the_reward_noise(tmp_path):
    # One-step episodes: the regression targets are the rewards, so the residual variance is the reward noise's.
    kwargs = {**SMALL, "posterior_batch_size": 1_500, "prior_variance": 1.0}
    model = BDQN("MlpPolicy", NoisyBandit(), noise_variance="auto_4.0", seed=0, **kwargs)
    assert model.learns_noise_variance and model.noise_variance_estimate == 4.0
    model.learn(1_500)
    # 1,500 samples: the estimate's relative std is sqrt(2 / 1500) ~ 4%.
    assert model.noise_variance_estimate == pytest.approx(NoisyBandit.noise_std**2, rel=0.2)
    model.save(tmp_path / "model.zip")
    loaded = BDQN.load(tmp_path / "model.zip")
    assert loaded.noise_variance == "auto_4.0" and loaded.noise_variance_estimate == model.noise_variance_estimate


def test_non_discrete_action_space_is_refused():
    with pytest.raises(AssertionError, match="Discrete"):
        BDQN("MlpPolicy", "Pendulum-v1")


@pytest.mark.parametrize("kwargs", [dict(replay_buffer_class=ReplayBuffer), dict(n_steps=3)])
def test_replay_buffer_options(kwargs):
    model = small_model(seed=0, **kwargs)
    model.learn(300)
    assert model.n_posterior_updates == expected_refreshes(300)
    if "n_steps" in kwargs:
        assert model.replay_buffer.sample(4).discounts is not None  # n-step discounts reach the targets


def test_posterior_update_runs_after_the_target_update_of_its_step(tmp_path):
    # T_bayes = T_target: Algorithm 1 updates the target torso first, so the posterior sees phi_target == phi
    # (learning_starts = T_bayes: no warm-up refreshes before the first T_bayes)
    model = small_model(seed=0, target_update_interval=100, posterior_update_interval=100, learning_starts=100)
    seen = []
    is_online = model._target_is_online
    model._target_is_online = lambda: seen.append(is_online()) or seen[-1]  # type: ignore[method-assign]
    model.learn(400)
    assert seen == [True] * 4
    # a pending update survives a checkpoint taken before it ran
    model.posterior_update_pending = True
    model.save(tmp_path / "pending.zip")
    loaded = BDQN.load(tmp_path / "pending.zip", env=model.get_env())
    assert loaded.posterior_update_pending
    loaded.learn(4, reset_num_timesteps=False)
    assert not loaded.posterior_update_pending and loaded.n_posterior_updates == 5


def test_tensorboard_and_callbacks_see_posterior_logs(tmp_path):
    seen_keys: set[str] = set()

    class Spy(BaseCallback):
        def _on_rollout_end(self) -> None:
            seen_keys.update(self.logger.name_to_value)

        def _on_step(self) -> bool:
            return True

    model = small_model(seed=0, tensorboard_log=str(tmp_path))
    model.learn(400, callback=[Spy()], tb_log_name="run")
    assert (tmp_path / "run_1").is_dir()
    assert any(path.name.startswith("events.out.tfevents") for path in (tmp_path / "run_1").iterdir())
    # the user's callback runs after BDQN's own, so it sees the posterior logs of the same rollout
    assert {"posterior/n_updates", "posterior/update_time_s", "posterior/predictive_std"} <= seen_keys


def test_identity_env_is_solved():
    """SB3's test_identity: the greedy (posterior-mean) policy must solve a 5-way identity task."""
    from stable_baselines3.common.evaluation import evaluate_policy

    model = BDQN(
        "MlpPolicy",
        IdentityEnv(5),
        learning_starts=200,
        learning_rate=3e-3,
        buffer_size=5_000,
        train_freq=1,
        target_update_interval=100,
        sample_interval=20,
        posterior_update_interval=200,
        posterior_batch_size=2_000,
        policy_kwargs=dict(net_arch=[32], optimizer_class=th.optim.Adam),
        seed=0,
    )
    model.learn(2_000)
    mean_reward, _ = evaluate_policy(model, IdentityEnv(5), n_eval_episodes=20, warn=False)
    assert mean_reward >= 90  # of 100


def test_regression_targets():
    """Eq. 9: a_hat from the online torso and the Thompson draw, its value from the target torso and W_target."""
    model = small_model(seed=0)
    model.learn(200)
    head = model.policy.blr_head
    with th.no_grad():
        for parameter in model.feature_net_target.parameters():  # make the target torso differ
            parameter.add_(0.1 * th.randn_like(parameter))
        head.thompson_weights[0] = head.posterior_mean.flip(0)  # a draw whose greedy actions differ from W_target's
        batch = model.replay_buffer.sample(64)
        target_q = model.feature_net_target(batch.next_observations) @ head.posterior_mean.T
        a_hat = (model.feature_net(batch.next_observations) @ head.thompson_weights[0].T).argmax(dim=1)
        next_q = target_q.gather(1, a_hat[:, None])
        # the double-DQN action differs from the target's own greedy one somewhere, or the check could not tell them
        assert not th.equal(next_q, target_q.max(dim=1, keepdim=True).values)
        expected = batch.rewards + (1 - batch.dones) * model.gamma * next_q
        actual = model._regression_targets(batch.next_observations, batch.rewards, batch.dones, model.gamma)
    assert th.allclose(actual, expected)


def test_user_optimizer_kwargs_are_kept():
    model = BDQN("MlpPolicy", "CartPole-v1", policy_kwargs=dict(optimizer_kwargs=dict(alpha=0.9)))
    assert isinstance(model.policy.optimizer, th.optim.RMSprop)
    assert model.policy.optimizer.defaults["alpha"] == 0.9


def prior_model(**kwargs) -> BDQN:
    return small_model(seed=0, policy_kwargs=dict(net_arch=[16], optimizer_class=th.optim.Adam, prior_scale=2.0), **kwargs)


def test_prior_torso_is_fixed_independent_and_added_to_the_features():
    model = prior_model()
    torso = model.feature_net
    assert torso.prior_mlp is not None and torso.prior_extractor is not None
    # independently initialised: the prior is not a copy of the trained layers
    assert not th.equal(torso.prior_mlp[0].weight, torso.mlp[0].weight)
    prior_state = deepcopy(torso.prior_mlp.state_dict())
    model.learn(400)
    for key, value in torso.prior_mlp.state_dict().items():
        assert th.equal(value, prior_state[key]), key
    # the optimizer holds the trained part only, and the target torso has the same prior
    optimized = {id(parameter) for group in model.policy.optimizer.param_groups for parameter in group["params"]}
    assert optimized == {id(parameter) for parameter in torso.mlp.parameters()}
    target = model.feature_net_target.prior_mlp
    assert target is not None
    for key, value in target.state_dict().items():
        assert th.equal(value, prior_state[key]), key
    obs = th.as_tensor(np.random.default_rng(0).normal(size=(5, 4)), dtype=th.float32)
    with th.no_grad():
        trained = torso.mlp(torso.extract_features(obs, torso.features_extractor))
        prior = torso.prior_mlp(torso.extract_features(obs, torso.prior_extractor))
        th.testing.assert_close(torso(obs), trained + 2.0 * prior)


def test_prior_torso_survives_save_load(tmp_path):
    model = prior_model()
    model.learn(200)
    model.save(tmp_path / "prior.zip")
    loaded = BDQN.load(tmp_path / "prior.zip")
    assert loaded.feature_net.prior_scale == 2.0
    obs = th.as_tensor(np.random.default_rng(1).normal(size=(7, 4)), dtype=th.float32)
    with th.no_grad():
        assert th.equal(loaded.feature_net(obs), model.feature_net(obs))
    loaded_parameters = [p for group in loaded.policy.optimizer.param_groups for p in group["params"]]
    assert all(parameter.requires_grad for parameter in loaded_parameters)
    assert not any(parameter.requires_grad for parameter in loaded.feature_net.prior_mlp.parameters())  # type: ignore[union-attr]
    model.policy.q_net.save(tmp_path / "q_net.pth")
    q_net = BLRQNetwork.load(tmp_path / "q_net.pth")
    with th.no_grad():
        assert th.equal(q_net(obs), model.policy.q_net(obs))


def test_prior_torso_on_images_stays_in_eval_mode():
    env = FakeImageEnv(screen_height=40, screen_width=40, n_channels=1, discrete=True)
    model = BDQN("CnnPolicy", env, learning_starts=10, buffer_size=100, policy_kwargs=dict(prior_scale=1.0), seed=0)
    torso = model.feature_net
    assert torso.prior_extractor is not None and isinstance(torso.prior_extractor, NatureCNN)
    assert not th.equal(torso.prior_extractor.cnn[0].weight, torso.features_extractor.cnn[0].weight)
    model.policy.set_training_mode(True)
    assert torso.training and not torso.prior_extractor.training
