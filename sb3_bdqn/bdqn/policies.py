import copy
from typing import Any, Literal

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

from sb3_bdqn.common import blr


class FeatureNetwork(BasePolicy):
    """
    The BDQN torso: a features extractor followed by an MLP, ending in the feature layer phi(x).

    It is DQN's Q-network without its last linear layer, so ``phi`` has ``net_arch[-1]`` dimensions
    (``features_dim`` of the extractor when ``net_arch`` is empty).

    With ``prior_scale > 0`` the features are ``phi(x) = phi_trained(x) + prior_scale * phi_prior(x)``, where
    ``phi_prior`` is a second torso of the same architecture, initialised independently and never trained (a
    randomized prior function, Osband et al. 2018, placed on the BLR features): the fixed part keeps states that the
    trained part maps together apart, so the posterior stays uncertain about states it has not seen.

    :param observation_space: Observation space
    :param action_space: Action space
    :param features_extractor: Features extractor
    :param features_dim: Output dimension of the features extractor
    :param net_arch: Hidden layer sizes after the extractor; the last one is the BLR feature dim d
    :param activation_fn: Activation function (also applied after the last layer)
    :param normalize_images: Whether to normalize images or not, dividing by 255.0 (True by default)
    :param prior_scale: Scale of the fixed random prior torso added to phi (0: none)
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
        prior_scale: float = 0.0,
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
        if not prior_scale >= 0.0:
            raise ValueError(f"prior_scale must be a number >= 0 (0 turns the prior torso off), got {prior_scale}")
        self.prior_scale = float(prior_scale)
        self.prior_extractor: BaseFeaturesExtractor | None = None
        self.prior_mlp: nn.Module | None = None
        if self.prior_scale > 0:
            if not net_arch and not list(features_extractor.parameters()):
                raise ValueError(
                    "prior_scale > 0 needs a torso with parameters (a non-empty net_arch or a features extractor with "
                    "layers): a parameter-free torso has no random prior to draw"
                )
            # Same architecture, fresh initial weights (layers without reset_parameters keep the copied ones).
            self.prior_extractor = copy.deepcopy(features_extractor)
            self.prior_mlp = copy.deepcopy(self.mlp)
            for module in [*self.prior_extractor.modules(), *self.prior_mlp.modules()]:
                if hasattr(module, "reset_parameters"):
                    module.reset_parameters()  # type: ignore[operator]
            self.prior_extractor.requires_grad_(False)
            self.prior_mlp.requires_grad_(False)

    def forward(self, obs: PyTorchObs) -> th.Tensor:
        """
        :param obs: Observation
        :return: Features phi(x), shape (N, d)
        """
        features = self.mlp(self.extract_features(obs, self.features_extractor))
        if self.prior_mlp is None or self.prior_extractor is None:
            return features
        return features + self.prior_scale * self.prior_mlp(self.extract_features(obs, self.prior_extractor))

    def train(self, mode: bool = True) -> "FeatureNetwork":
        super().train(mode)
        # The prior is a fixed function: no batch statistics or dropout, whatever the mode.
        if self.prior_extractor is not None and self.prior_mlp is not None:
            self.prior_extractor.eval()
            self.prior_mlp.eval()
        return self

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
                prior_scale=self.prior_scale,
            )
        )
        return data


class BLRHead(nn.Module):
    """
    State of the Bayesian linear regression over phi(x), one weight vector per action: a plain holder of tensors.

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

    def __init__(self, n_actions: int, features_dim: int) -> None:
        super().__init__()
        self.n_actions = n_actions
        self.features_dim = features_dim
        self.register_buffer("posterior_mean", th.zeros(n_actions, features_dim))
        self.register_buffer("precision_cholesky", blr.prior_cholesky(n_actions, features_dim, 1.0))
        self.register_buffer("thompson_weights", th.zeros(1, n_actions, features_dim))

    @property
    def target_weights(self) -> th.Tensor:
        """``W_target`` of Algorithm 1, equal to the posterior mean."""
        return self.posterior_mean

    @property
    def n_samples(self) -> int:
        return self.thompson_weights.shape[0]

    def reset_to_prior(self, prior_variance: float, n_samples: int, covariance_scale: float = 1.0) -> None:
        """
        Algorithm 1, line 1: ``W_target ~ N(0, s^2 I)``, ``Cov = s^2 I``, then ``W ~ N(W_target, covariance_scale * Cov)``.

        A random rather than zero initial mean keeps the greedy action from sticking to action 0.
        """
        device = self.posterior_mean.device
        self.posterior_mean = th.randn(self.n_actions, self.features_dim, device=device) * prior_variance**0.5
        self.precision_cholesky = blr.prior_cholesky(self.n_actions, self.features_dim, prior_variance, device)
        self.resample(n_samples, covariance_scale=covariance_scale)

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

    @staticmethod
    def q_values(features: th.Tensor, weights: th.Tensor) -> th.Tensor:
        """
        :param features: phi(x), shape (N, d)
        :param weights: (|A|, d) for one weight set shared by all rows, or (N, |A|, d) for one set per row
        :return: Q-values, shape (N, |A|)
        """
        if weights.ndim == 2:
            return features @ weights.T
        return th.bmm(weights, features.unsqueeze(-1)).squeeze(-1)

    def _load_from_state_dict(self, state_dict: dict[str, Any], prefix: str, *args: Any, **kwargs: Any) -> None:
        # The number of draws follows n_envs, which may differ between save and load: adopt the saved shape.
        saved = state_dict.get(prefix + "thompson_weights")
        if saved is not None and saved.shape != self.thompson_weights.shape:
            self.thompson_weights = th.empty_like(saved, device=self.thompson_weights.device)
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)


class BLRQNetwork(BasePolicy):
    """
    SB3 ``QNetwork``'s interface over a BDQN torso and BLR weights: ``Q(x) = W^T phi(x)``, shape (N, |A|).

    ``BDQNPolicy.q_net`` uses the online torso and the posterior mean; ``q_net_target`` the target torso and
    ``W_target``. Both hold the policy's own modules (not copies), so code written for DQN's ``q_net``
    (inspecting or exporting Q-values, BatchNorm train/eval handling, ``features_extractor`` checks) sees the
    trained parameters. Built without ``feature_net`` / ``blr_head`` (as ``BLRQNetwork.load`` does), it makes
    its own, so that ``q_net.save(path)`` and ``BLRQNetwork.load(path)`` round-trip like SB3's ``QNetwork``.

    :param observation_space: Observation space
    :param action_space: Action space
    :param features_extractor: Features extractor of the torso
    :param features_dim: Output dimension of the features extractor
    :param net_arch: Hidden layer sizes of the torso after the extractor; the last one is d
    :param activation_fn: Activation function
    :param normalize_images: Whether to normalize images or not, dividing by 255.0 (True by default)
    :param weights: The head's weights to use: ``"posterior_mean"`` or ``"target_weights"`` (``W_target``)
    :param feature_net: The torso phi to use (default: a new one from the arguments above)
    :param blr_head: The BLR head to use (default: a new one)
    :param prior_scale: Scale of the torso's fixed random prior (see :class:`FeatureNetwork`)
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
        weights: Literal["posterior_mean", "target_weights"] = "posterior_mean",
        feature_net: FeatureNetwork | None = None,
        blr_head: BLRHead | None = None,
        prior_scale: float = 0.0,
    ) -> None:
        super().__init__(
            observation_space, action_space, features_extractor=features_extractor, normalize_images=normalize_images
        )
        if feature_net is None:
            feature_net = FeatureNetwork(
                observation_space,
                action_space,
                features_extractor,
                features_dim,
                net_arch,
                activation_fn,
                normalize_images,
                prior_scale,
            )
        if blr_head is None:
            blr_head = BLRHead(int(action_space.n), feature_net.phi_dim)
        self.feature_net = feature_net
        self.blr_head = blr_head
        self.weights = weights
        self.features_dim = feature_net.features_dim
        self.net_arch = feature_net.net_arch
        self.activation_fn = feature_net.activation_fn
        self.prior_scale = feature_net.prior_scale

    @classmethod
    def over(
        cls, feature_net: FeatureNetwork, blr_head: BLRHead, weights: Literal["posterior_mean", "target_weights"]
    ) -> "BLRQNetwork":
        """The Q-network of an existing torso and head (shared, not copied)."""
        return cls(
            feature_net.observation_space,
            feature_net.action_space,
            feature_net.features_extractor,
            feature_net.features_dim,
            feature_net.net_arch,
            feature_net.activation_fn,
            feature_net.normalize_images,
            weights,
            feature_net,
            blr_head,
            feature_net.prior_scale,
        )

    def forward(self, obs: PyTorchObs) -> th.Tensor:
        """
        :param obs: Observation
        :return: The estimated Q-Value for each action.
        """
        return self.blr_head.q_values(self.feature_net(obs), getattr(self.blr_head, self.weights))

    def _predict(self, observation: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        return self(observation).argmax(dim=1).reshape(-1)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            dict(
                features_extractor=self.features_extractor,
                features_dim=self.features_dim,
                net_arch=self.net_arch,
                activation_fn=self.activation_fn,
                weights=self.weights,
                prior_scale=self.prior_scale,
            )
        )
        return data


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
    :param prior_scale: Scale of a fixed random prior torso added to the features phi (0, the default: none;
        see :class:`FeatureNetwork`). Online and target torsos share the same prior.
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
        prior_scale: float = 0.0,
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
            "prior_scale": prior_scale,
        }
        self._build(lr_schedule)

    def _build(self, lr_schedule: Schedule) -> None:
        self.feature_net = self.make_feature_net()
        self.feature_net_target = self.make_feature_net()
        self.feature_net_target.load_state_dict(self.feature_net.state_dict())
        self.feature_net_target.set_training_mode(False)
        assert isinstance(self.action_space, spaces.Discrete)
        self.blr_head = BLRHead(int(self.action_space.n), self.feature_net.phi_dim).to(self.device)
        # SB3 DQN's q_net / q_net_target. A tuple is not registered as a submodule, so the state dict (the file
        # format) keeps a single copy of each tensor, under feature_net / feature_net_target / blr_head.
        self._q_networks = (
            BLRQNetwork.over(self.feature_net, self.blr_head, "posterior_mean"),
            BLRQNetwork.over(self.feature_net_target, self.blr_head, "target_weights"),
        )
        parameters = [parameter for parameter in self.feature_net.parameters() if parameter.requires_grad]
        # A parameter-free torso (net_arch=[] on a parameter-free extractor) is a fixed feature map: the BLR
        # alone learns, and torch refuses an empty parameter list, so the optimizer gets one empty group.
        self.optimizer = self.optimizer_class(  # type: ignore[call-arg]
            parameters if parameters else [{"params": []}],
            lr=lr_schedule(1),
            **self.optimizer_kwargs,
        )

    @property
    def q_net(self) -> BLRQNetwork:
        """Online Q-network: the online torso and the posterior mean (what ``predict(deterministic=True)`` uses)."""
        return self._q_networks[0]

    @property
    def q_net_target(self) -> BLRQNetwork:
        """Target Q-network: the target torso and ``W_target``."""
        return self._q_networks[1]

    def make_feature_net(self) -> FeatureNetwork:
        # Make sure we always have separate networks for features extractors etc
        net_args = self._update_features_extractor(self.net_args, features_extractor=None)
        return FeatureNetwork(**net_args).to(self.device)

    def forward(self, obs: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        return self._predict(obs, deterministic=deterministic)

    def _predict(self, obs: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        """
        Greedy actions on the posterior mean (``deterministic``) or on the Thompson draws: with one row per environment
        (``n_envs`` rows), row i acts on environment i's draw, as when acting in ``learn``; any other number of rows
        acts on environment 0's draw.
        """
        features = self.feature_net(obs)
        draws = self.blr_head.thompson_weights
        if deterministic:
            weights = self.blr_head.posterior_mean
        else:
            weights = draws if features.shape[0] == draws.shape[0] else draws[0]
        return self.blr_head.q_values(features, weights).argmax(dim=1).reshape(-1)

    def thompson_actions(
        self, obs: PyTorchObs, weights: th.Tensor, with_mean_actions: bool = False
    ) -> tuple[th.Tensor, th.Tensor | None]:
        """
        Greedy actions on explicitly given weights, from one pass of the torso.

        :param obs: Observations, N rows
        :param weights: (|A|, d) shared by every row, or (N, |A|, d): row i acts on ``weights[i]``
        :param with_mean_actions: also return the posterior-mean greedy actions (same features)
        :return: ``(actions, mean_actions or None)``, shape (N,)
        """
        features = self.feature_net(obs)
        head = self.blr_head
        if not with_mean_actions:
            return head.q_values(features, weights).argmax(dim=1), None
        if weights.ndim == 3 and weights.shape[0] > 1:
            return head.q_values(features, weights).argmax(dim=1), head.q_values(features, head.posterior_mean).argmax(dim=1)
        # one fused product for both weight sets
        both = features @ th.cat([weights.reshape(head.n_actions, -1), head.posterior_mean]).T
        actions = both.view(-1, 2, head.n_actions).argmax(dim=2)
        return actions[:, 0], actions[:, 1]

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
                prior_scale=self.net_args["prior_scale"],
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
    Policy class for BDQN when using images as input: :class:`BDQNPolicy` with the Nature CNN as features extractor
    (512 features, as in the paper). Takes the parameters of :class:`BDQNPolicy`.
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Discrete,
        lr_schedule: Schedule,
        *,
        features_extractor_class: type[BaseFeaturesExtractor] = NatureCNN,
        **kwargs: Any,
    ) -> None:
        super().__init__(
            observation_space, action_space, lr_schedule, features_extractor_class=features_extractor_class, **kwargs
        )


class MultiInputPolicy(BDQNPolicy):
    """
    Policy class for BDQN when using dict observations as input: :class:`BDQNPolicy` with SB3's ``CombinedExtractor``.
    Takes the parameters of :class:`BDQNPolicy`.
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Discrete,
        lr_schedule: Schedule,
        *,
        features_extractor_class: type[BaseFeaturesExtractor] = CombinedExtractor,
        **kwargs: Any,
    ) -> None:
        super().__init__(
            observation_space, action_space, lr_schedule, features_extractor_class=features_extractor_class, **kwargs
        )
