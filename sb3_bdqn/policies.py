from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.torch_layers import (
    BaseFeaturesExtractor,
    CombinedExtractor,
    FlattenExtractor,
    NatureCNN,
    create_mlp,
)
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

from sb3_bdqn import blr


class FeatureNetwork(BasePolicy):
    """
    The BDQN torso: a features extractor followed by an MLP, ending in the feature layer phi(x).

    It is DQN's Q-network without its last linear layer, so ``phi`` has ``net_arch[-1]`` dimensions
    (``features_dim`` of the extractor when ``net_arch`` is empty).

    :param observation_space: Observation space
    :param action_space: Action space
    :param features_extractor: Features extractor
    :param features_dim: Output dimension of the features extractor
    :param net_arch: Hidden layer sizes after the extractor; the last one is the BLR feature dim d
    :param activation_fn: Activation function (also applied after the last layer)
    :param normalize_images: Whether to normalize images or not, dividing by 255.0 (True by default)
    """

    action_space: spaces.Discrete

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Discrete,
        features_extractor: BaseFeaturesExtractor,
        features_dim: int,
        net_arch: list[int] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_images: bool = True,
    ) -> None:
        super().__init__(
            observation_space,
            action_space,
            features_extractor=features_extractor,
            normalize_images=normalize_images,
        )
        if net_arch is None:
            net_arch = [64, 64]
        if features_dim <= 0 or any(int(units) <= 0 for units in net_arch):
            raise ValueError(
                f"the BDQN torso needs a positive feature size: got features_dim={features_dim} and net_arch={net_arch}"
            )
        self.net_arch = net_arch
        self.activation_fn = activation_fn
        self.features_dim = features_dim
        self.phi_dim = net_arch[-1] if net_arch else features_dim
        layers = create_mlp(features_dim, net_arch[-1], net_arch[:-1], activation_fn) if net_arch else []
        # create_mlp ends on a bare Linear: phi is that layer's activation, like DQN's penultimate layer.
        self.mlp = nn.Sequential(*layers, activation_fn()) if net_arch else nn.Identity()

    def forward(self, obs: PyTorchObs) -> th.Tensor:
        """
        :param obs: Observation
        :return: Features phi(x), shape (N, d)
        """
        return self.mlp(self.extract_features(obs, self.features_extractor))

    def _predict(self, observation: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        raise NotImplementedError("FeatureNetwork outputs features; act with BDQNPolicy")

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            dict(
                net_arch=self.net_arch,
                features_dim=self.features_dim,
                activation_fn=self.activation_fn,
                features_extractor=self.features_extractor,
            )
        )
        return data


class BLRHead(nn.Module):
    """
    State of the Bayesian linear regression over phi(x), one weight vector per action.

    Registered buffers (they move with ``.to(device)`` and are saved in ``policy.pth``):

    - ``posterior_mean`` (|A|, d): the posterior mean, which is also ``W_target``: Algorithm 1 sets
      ``W_target`` to the mean at every posterior update, so both are one tensor;
    - ``precision_cholesky`` (|A|, d, d), float64: lower Cholesky factor of every ``Xi_a^-1``;
    - ``thompson_weights`` (n, |A|, d): the current Thompson draws of ``W``, one per environment.

    :param n_actions: Number of actions |A|
    :param features_dim: Feature dimension d
    """

    posterior_mean: th.Tensor
    precision_cholesky: th.Tensor
    thompson_weights: th.Tensor
    disagreement_every: int = 8

    def __init__(self, n_actions: int, features_dim: int) -> None:
        super().__init__()
        self.n_actions = n_actions
        self.features_dim = features_dim
        self.register_buffer("posterior_mean", th.zeros(n_actions, features_dim))
        self.register_buffer("precision_cholesky", blr.prior_cholesky(n_actions, features_dim, 1.0))
        self.register_buffer("thompson_weights", th.zeros(1, n_actions, features_dim))
        # (Thompson, mean-greedy) action pairs, counted in bulk: no extra device sync per env step
        self._n_calls = 0
        self._action_pairs: list[th.Tensor] = []
        self._n_disagreements = 0
        self._n_thompson_actions = 0

    @property
    def target_weights(self) -> th.Tensor:
        """``W_target`` of Algorithm 1, equal to the posterior mean."""
        return self.posterior_mean

    @property
    def n_samples(self) -> int:
        return self.thompson_weights.shape[0]

    def reset_to_prior(self, prior_variance: float, n_samples: int) -> None:
        """
        Algorithm 1, line 1: ``W_target ~ N(0, s^2 I)``, ``Cov = s^2 I``, then ``W ~ N(W_target, Cov)``.

        A random rather than zero initial mean keeps the greedy action from sticking to action 0.
        """
        device = self.posterior_mean.device
        self.posterior_mean = th.randn(self.n_actions, self.features_dim, device=device) * prior_variance**0.5
        self.precision_cholesky = blr.prior_cholesky(self.n_actions, self.features_dim, prior_variance, device)
        self.resample(n_samples)

    def set_posterior(self, mean: th.Tensor, precision_cholesky: th.Tensor) -> None:
        self.posterior_mean.copy_(mean)
        self.precision_cholesky.copy_(precision_cholesky)

    def resample(self, n_samples: int | None = None, indices: list[int] | None = None, covariance_scale: float = 1.0) -> None:
        """
        Draw new Thompson weights from the posterior.

        :param n_samples: Number of draws to hold (default: keep the current number)
        :param indices: Redraw only these draws (e.g. the environments whose episode just ended)
        :param covariance_scale: Factor on the posterior covariance
        """
        n_samples = self.n_samples if n_samples is None else n_samples
        if indices is None:
            draws = blr.sample_weights(self.posterior_mean, self.precision_cholesky, n_samples, covariance_scale)
            self.thompson_weights = draws.to(self.posterior_mean.dtype)
        else:
            draws = blr.sample_weights(self.posterior_mean, self.precision_cholesky, len(indices), covariance_scale)
            self.thompson_weights[indices] = draws.to(self.thompson_weights.dtype)

    def q_values(self, features: th.Tensor, weights: th.Tensor) -> th.Tensor:
        """
        :param features: phi(x), shape (N, d)
        :param weights: (|A|, d) for one weight set, or (N, |A|, d) for one set per row
        :return: Q-values, shape (N, |A|)
        """
        if weights.ndim == 2:
            return features @ weights.T
        return th.bmm(weights, features.unsqueeze(-1)).squeeze(-1)

    def thompson_q_values(self, features: th.Tensor) -> th.Tensor:
        """Q-values under the Thompson draws: row i uses draw i when there is one draw per row, else draw 0."""
        if self.n_samples > 1 and features.shape[0] == self.n_samples:
            return self.q_values(features, self.thompson_weights)
        return self.q_values(features, self.thompson_weights[0])

    def thompson_actions(self, features: th.Tensor) -> th.Tensor:
        """
        Greedy actions under the Thompson draws.

        Every ``disagreement_every``-th call also computes the mean-greedy actions, to log how often they differ
        (``rollout/thompson_disagreement``): an unbiased estimate that keeps the per-step cost at DQN's.
        """
        self._n_calls += 1
        if self._n_calls % self.disagreement_every != 0:
            return self.thompson_q_values(features).argmax(dim=1)
        if self.n_samples > 1 and features.shape[0] == self.n_samples:
            actions = self.thompson_q_values(features).argmax(dim=1)
            pairs = th.stack([actions, self.q_values(features, self.posterior_mean).argmax(dim=1)], dim=1)
        else:
            both = features @ th.cat([self.thompson_weights[0], self.posterior_mean]).T
            pairs = both.view(-1, 2, self.n_actions).argmax(dim=2)
        self._action_pairs.append(pairs)
        if len(self._action_pairs) >= 1024:  # bound the memory when predict() is called outside learn()
            self._fold_action_pairs()
        return pairs[:, 0]

    def _fold_action_pairs(self) -> None:
        if self._action_pairs:
            pairs = th.cat(self._action_pairs)
            self._action_pairs = []
            self._n_disagreements += int((pairs[:, 0] != pairs[:, 1]).sum())
            self._n_thompson_actions += pairs.shape[0]

    def pop_disagreement_rate(self) -> float | None:
        """Fraction of Thompson actions that differed from the mean-greedy action since the last call."""
        self._fold_action_pairs()
        if self._n_thompson_actions == 0:
            return None
        rate = self._n_disagreements / self._n_thompson_actions
        self._n_disagreements = self._n_thompson_actions = 0
        return rate

    def _load_from_state_dict(self, state_dict: dict[str, Any], prefix: str, *args: Any, **kwargs: Any) -> None:
        # The number of draws follows n_envs, which may differ between save and load: adopt the saved shape.
        saved = state_dict.get(prefix + "thompson_weights")
        if saved is not None and saved.shape != self.thompson_weights.shape:
            self.thompson_weights = th.empty_like(saved, device=self.thompson_weights.device)
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)


class BDQNPolicy(BasePolicy):
    """
    Policy of BDQN: online and target torsos and a BLR head.

    The optimizer covers the online torso only; the BLR weights are never trained by gradient.
    ``deterministic=True`` acts greedily w.r.t. the posterior mean, ``deterministic=False`` w.r.t. the
    current Thompson draw of ``W``.

    :param observation_space: Observation space
    :param action_space: Action space
    :param lr_schedule: Learning rate schedule (could be constant)
    :param net_arch: Hidden layer sizes after the features extractor; the last one is the feature dim d
    :param activation_fn: Activation function
    :param features_extractor_class: Features extractor to use.
    :param features_extractor_kwargs: Keyword arguments to pass to the features extractor.
    :param normalize_images: Whether to normalize images or not, dividing by 255.0 (True by default)
    :param optimizer_class: The optimizer to use, ``th.optim.Adam`` by default
    :param optimizer_kwargs: Additional keyword arguments, excluding the learning rate, to pass to the optimizer
    """

    feature_net: FeatureNetwork
    feature_net_target: FeatureNetwork
    blr_head: BLRHead

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Discrete,
        lr_schedule: Schedule,
        net_arch: list[int] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        features_extractor_class: type[BaseFeaturesExtractor] = FlattenExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
    ) -> None:
        super().__init__(
            observation_space,
            action_space,
            features_extractor_class,
            features_extractor_kwargs,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            normalize_images=normalize_images,
        )
        if net_arch is None:
            net_arch = [] if features_extractor_class == NatureCNN else [64, 64]
        self.net_arch = net_arch
        self.activation_fn = activation_fn
        self.net_args = {
            "observation_space": self.observation_space,
            "action_space": self.action_space,
            "net_arch": self.net_arch,
            "activation_fn": self.activation_fn,
            "normalize_images": normalize_images,
        }
        self._build(lr_schedule)

    def _build(self, lr_schedule: Schedule) -> None:
        self.feature_net = self.make_feature_net()
        self.feature_net_target = self.make_feature_net()
        self.feature_net_target.load_state_dict(self.feature_net.state_dict())
        self.feature_net_target.set_training_mode(False)
        assert isinstance(self.action_space, spaces.Discrete)
        self.blr_head = BLRHead(int(self.action_space.n), self.feature_net.phi_dim).to(self.device)
        self.optimizer = self.optimizer_class(  # type: ignore[call-arg]
            self.feature_net.parameters(),
            lr=lr_schedule(1),
            **self.optimizer_kwargs,
        )

    def make_feature_net(self) -> FeatureNetwork:
        # Make sure we always have separate networks for features extractors etc
        net_args = self._update_features_extractor(self.net_args, features_extractor=None)
        return FeatureNetwork(**net_args).to(self.device)

    def forward(self, obs: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        return self._predict(obs, deterministic=deterministic)

    def _predict(self, obs: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        features = self.feature_net(obs)
        if deterministic:
            return self.blr_head.q_values(features, self.blr_head.posterior_mean).argmax(dim=1).reshape(-1)
        return self.blr_head.thompson_actions(features).reshape(-1)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            dict(
                net_arch=self.net_args["net_arch"],
                activation_fn=self.net_args["activation_fn"],
                lr_schedule=self._dummy_schedule,  # dummy lr schedule, not needed for loading policy alone
                optimizer_class=self.optimizer_class,
                optimizer_kwargs=self.optimizer_kwargs,
                features_extractor_class=self.features_extractor_class,
                features_extractor_kwargs=self.features_extractor_kwargs,
            )
        )
        return data

    def set_training_mode(self, mode: bool) -> None:
        """
        Put the policy in either training or evaluation mode.

        :param mode: if true, set to training mode, else set to evaluation mode
        """
        self.feature_net.set_training_mode(mode)
        self.training = mode


MlpPolicy = BDQNPolicy


class CnnPolicy(BDQNPolicy):
    """
    Policy class for BDQN when using images as input: the Nature CNN with 512 features, as in the paper.

    :param observation_space: Observation space
    :param action_space: Action space
    :param lr_schedule: Learning rate schedule (could be constant)
    :param net_arch: Hidden layer sizes after the features extractor (none by default: d = 512)
    :param activation_fn: Activation function
    :param features_extractor_class: Features extractor to use.
    :param features_extractor_kwargs: Keyword arguments to pass to the features extractor.
    :param normalize_images: Whether to normalize images or not, dividing by 255.0 (True by default)
    :param optimizer_class: The optimizer to use, ``th.optim.Adam`` by default
    :param optimizer_kwargs: Additional keyword arguments, excluding the learning rate, to pass to the optimizer
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Discrete,
        lr_schedule: Schedule,
        net_arch: list[int] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        features_extractor_class: type[BaseFeaturesExtractor] = NatureCNN,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
    ) -> None:
        super().__init__(
            observation_space,
            action_space,
            lr_schedule,
            net_arch,
            activation_fn,
            features_extractor_class,
            features_extractor_kwargs,
            normalize_images,
            optimizer_class,
            optimizer_kwargs,
        )


class MultiInputPolicy(BDQNPolicy):
    """
    Policy class for BDQN when using dict observations as input.

    :param observation_space: Observation space
    :param action_space: Action space
    :param lr_schedule: Learning rate schedule (could be constant)
    :param net_arch: Hidden layer sizes after the features extractor; the last one is the feature dim d
    :param activation_fn: Activation function
    :param features_extractor_class: Features extractor to use.
    :param features_extractor_kwargs: Keyword arguments to pass to the features extractor.
    :param normalize_images: Whether to normalize images or not, dividing by 255.0 (True by default)
    :param optimizer_class: The optimizer to use, ``th.optim.Adam`` by default
    :param optimizer_kwargs: Additional keyword arguments, excluding the learning rate, to pass to the optimizer
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.Discrete,
        lr_schedule: Schedule,
        net_arch: list[int] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        features_extractor_class: type[BaseFeaturesExtractor] = CombinedExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
    ) -> None:
        super().__init__(
            observation_space,
            action_space,
            lr_schedule,
            net_arch,
            activation_fn,
            features_extractor_class,
            features_extractor_kwargs,
            normalize_images,
            optimizer_class,
            optimizer_kwargs,
        )
