"""Training options of BDQN and SU that SB3 defines: gradient clipping, ``gradient_steps=-1`` and learning-rate schedules."""

import itertools
import math

import pytest
import torch as th
from gymnasium.wrappers import TransformReward
from precision import U32, U64, gamma
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.envs import IdentityEnv
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from sb3_bdqn import BDQN, SU

BDQN_SMALL = dict(
    learning_starts=0,
    buffer_size=1_000,
    batch_size=16,
    target_update_interval=50,
    sample_interval=20,
    posterior_update_interval=100,
    posterior_batch_size=200,
    policy_kwargs=dict(net_arch=[16], optimizer_class=th.optim.Adam),
    learning_rate=1e-3,
)
SU_SMALL = dict(
    learning_starts=0,
    buffer_size=1_000,
    batch_size=16,
    n_policy_samples=4,
    policy_kwargs=dict(net_arch=[16], reward_features_dim=8),
    learning_rate=1e-3,
)
SMALL = {BDQN: BDQN_SMALL, SU: SU_SMALL}
#: torch's clip_grad_norm_ scales the gradients by max_norm / (norm + CLIP_EPS), capped at 1
CLIP_EPS = 1e-6


def record_optimizer_steps(model: BDQN | SU, record) -> None:
    """Call ``record(model)`` just before every optimizer step, with the gradients about to be applied in place."""
    model.policy.optimizer.register_step_pre_hook(lambda optimizer, args, kwargs: record(model))


def record_train_calls(model: BDQN | SU) -> list[tuple[int, int]]:
    """``(num_timesteps, gradient_steps)`` of every call to ``model.train`` from now on."""
    calls: list[tuple[int, int]] = []
    train = model.train

    def recording_train(gradient_steps: int, batch_size: int = 100) -> None:
        calls.append((model.num_timesteps, gradient_steps))
        train(gradient_steps=gradient_steps, batch_size=batch_size)

    model.train = recording_train  # type: ignore[method-assign]
    return calls


def gradient_norm(gradients: list[th.Tensor]) -> float:
    return math.sqrt(sum(float(g.double().square().sum()) for g in gradients))


def large_reward_cartpole() -> VecEnv:
    """CartPole with rewards of 1000: gradients far longer than the default ``max_grad_norm`` of 10."""
    return make_vec_env("CartPole-v1", seed=0, wrapper_class=TransformReward, wrapper_kwargs=dict(func=lambda r: 1000 * r))


@pytest.mark.parametrize("algo", [BDQN, SU])
@pytest.mark.parametrize("max_grad_norm", [1.0, None])
def test_max_grad_norm_bounds_the_applied_gradient(algo, max_grad_norm):
    """
    The gradient an optimizer step applies is the backward pass's, rescaled to norm ``max_grad_norm`` where it is
    longer (same direction); with ``max_grad_norm=None`` it is the backward pass's, although longer than 10 (the default).
    """
    model = algo("MlpPolicy", large_reward_cartpole(), seed=0, max_grad_norm=max_grad_norm, **SMALL[algo])
    parameters = [p for p in model.policy.parameters() if p.requires_grad]
    backward: dict[int, th.Tensor] = {}
    for index, parameter in enumerate(parameters):
        # the gradient as the backward pass computes it, before anything rescales it (one backward per step)
        parameter.register_hook(lambda grad, index=index: backward.__setitem__(index, grad.detach().clone()))
    steps: list[tuple[list[th.Tensor], list[th.Tensor]]] = []

    def record(model) -> None:
        computed = [backward.pop(i, th.zeros_like(p)) for i, p in enumerate(parameters)]
        applied = [th.zeros_like(p) if p.grad is None else p.grad.detach().clone() for p in parameters]
        steps.append((computed, applied))

    record_optimizer_steps(model, record)
    model.learn(64)
    assert len(steps) == model._n_updates > 0
    n_values = sum(p.numel() for p in parameters)
    # float32 rounding of the norm (a sum of n squares, then a square root) and of the scaling, relative
    tolerance = gamma(n_values + 2, U32)
    computed_norms = [gradient_norm(computed) for computed, _ in steps]
    assert min(computed_norms) > 10 * (1 + tolerance)  # so a clip at 1 or at the default 10 would show
    for (computed, applied), norm in zip(steps, computed_norms, strict=True):
        if max_grad_norm is None or norm <= max_grad_norm:
            for c, a in zip(computed, applied, strict=True):
                assert th.equal(a, c)
            continue
        scale = max_grad_norm / (norm + CLIP_EPS)
        applied_norm = gradient_norm(applied)
        assert applied_norm <= max_grad_norm * (1 + tolerance)
        assert applied_norm >= norm * scale * (1 - tolerance)
        for c, a in zip(computed, applied, strict=True):
            th.testing.assert_close(a.double(), c.double() * scale, rtol=tolerance, atol=0.0)


def staggered_identity_envs() -> DummyVecEnv:
    """Two envs whose episodes last 3 and 5 steps: some end apart, some (every 15 steps) together."""
    return DummyVecEnv([lambda: IdentityEnv(2, ep_length=3), lambda: IdentityEnv(2, ep_length=5)])


@pytest.mark.parametrize(
    "algo,train_freq,make_env,expected",
    [
        # 2 envs, a rollout of 4 steps of both: 8 transitions each
        (BDQN, 4, lambda: make_vec_env("CartPole-v1", n_envs=2, seed=0), [(8 * k, 8) for k in range(1, 9)]),
        (SU, 4, lambda: make_vec_env("CartPole-v1", n_envs=2, seed=0), [(8 * k, 8) for k in range(1, 9)]),
        # SU's episode rollouts with several envs: until an episode ends in any env (steps 3, 5, 6, 9, 10, 12, 15, 18...)
        (
            SU,
            (1, "episode"),
            staggered_identity_envs,
            [(2 * t, 2 * (t - s)) for s, t in itertools.pairwise([0, 3, 5, 6, 9, 10, 12, 15, 18, 20])],
        ),
    ],
)
def test_gradient_steps_minus_one_trains_once_per_collected_transition(algo, train_freq, make_env, expected):
    """``gradient_steps=-1``: after each rollout, as many gradient steps (optimizer steps) as transitions it collected."""
    model = algo("MlpPolicy", make_env(), seed=0, train_freq=train_freq, gradient_steps=-1, **SMALL[algo])
    calls = record_train_calls(model)
    optimizer_steps = []
    record_optimizer_steps(model, lambda model: optimizer_steps.append(model.num_timesteps))
    model.learn(expected[-1][0])
    assert calls == expected
    assert model._n_updates == len(optimizer_steps) == sum(n for _, n in expected)
    assert optimizer_steps == [t for t, n in expected for _ in range(n)]


@pytest.mark.parametrize("algo", [BDQN, SU])
def test_learning_rate_schedule_sets_the_optimizer_lr_as_progress_goes(algo):
    """A callable ``learning_rate`` of the progress remaining sets the optimizer's lr of every gradient step."""

    def schedule(progress_remaining: float) -> float:
        return 1e-3 * progress_remaining

    total = 96
    model = algo("MlpPolicy", "CartPole-v1", seed=0, **{**SMALL[algo], "learning_rate": schedule})
    assert [group["lr"] for group in model.policy.optimizer.param_groups] == [schedule(1.0)]
    seen: list[tuple[int, float]] = []
    record_optimizer_steps(
        model, lambda model: seen.append((model.num_timesteps, model.policy.optimizer.param_groups[0]["lr"]))
    )
    model.learn(total)
    # a step at num_timesteps t: progress remaining 1 - t / total (SB3's), train_freq 4 and 1 gradient step
    assert [t for t, _ in seen] == list(range(4, total + 1, 4))
    for t, lr in seen:
        assert math.isclose(lr, schedule(1.0 - t / total), rel_tol=4 * U64, abs_tol=0.0)
    lrs = [lr for _, lr in seen]
    assert all(later < earlier for earlier, later in itertools.pairwise(lrs))
    assert lrs[-1] == 0.0  # the last step is at progress 0
