"""
Policies of Successor Uncertainties (SU): reward features phi(s, a), successor features psi(s, a) and one
reward-weight vector w on a shared torso, plus the Bayesian linear regression (BLR) state of w.

``Q(s, a) = psi(s, a)^T w``; a Thompson draw ``w~ = w + eps``, ``eps ~ N(0, Sigma)``, gives ``psi^T w~``, a Q-function
whose errors are correlated across states and actions (``Cov = psi Sigma psi'^T``), which is what makes SU explore deeply.
"""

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
from torch.nn import functional as F

from sb3_bdqn.common import blr


def near_maxima(values: th.Tensor) -> th.Tensor:
    """
    Where each row attains its maximum over the last dimension, up to a relative tolerance of 1e-6.

    :param values: Values, shape (..., |A|)
    :return: Boolean mask, shape (..., |A|), at least one True per row
    """
    best = values.amax(dim=-1, keepdim=True)
    return values >= best - 1e-6 * (1.0 + best.abs())


def random_argmax(values: th.Tensor) -> th.Tensor:
    """
    Argmax over the last dimension with ties broken uniformly at random.

    SU's successor features start equal for every action (``psi_init``), so plain ``argmax`` would always pick
    action 0 there; the authors break ties with tiny random noise, this breaks only (near-)exact ties.

    :param values: Values, shape (..., |A|)
    :return: Indices, shape (...)
    """
    return th.where(near_maxima(values), th.rand_like(values, dtype=th.float32), -1.0).argmax(dim=-1)


class SUNetwork(BasePolicy):
    """
    One SU network: a torso h(s) (features extractor, then an optional MLP), the heads phi and psi, and the weights w.

    - ``phi(s, a) = ReLU(MLP(h(s)))`` reshaped to (|A|, d): non-negative reward features, with |Xavier| weights
      as in the authors' tabular code (``r(s, a) ~ phi(s, a)^T w``);
    - ``psi(s, a) = Linear(h(s))`` reshaped to (|A|, d), no bias: successor features; ``psi_init`` fills its
      weights with a constant (1 in the authors' tabular code, so that on one-hot states every unvisited
      ``(s, a)`` keeps ``psi = 1`` and a large posterior variance of Q); with ``shared_successor_features``,
      ``psi(s, a) = ReLU(u_a(h)) + ReLU(u_shared(h))`` from one biased linear layer of (|A| + 1) d outputs, the
      authors' Atari head: a part common to all actions beside each action's own;
    - ``w`` (d,): zero (``reward_weights_init="zero"``, the authors' tabular code) or Xavier-uniform as the weight of
      a ``Linear(d, 1)`` layer (``"xavier"``, their Atari code).

    ``normalize_reward_features`` anchors the scale of phi: ``phi^T w`` is unchanged by ``phi -> c phi, w -> w / c``,
    so without an anchor it drifts (seen on MinAtar: ``|phi| ~ 1e3``, ``|w| ~ 1e-3``), taking psi and the BLR's
    ``Sigma`` with it. ``True`` scales each ``phi(s, a)`` to unit L2 norm, so each observation adds exactly 1 to the
    trace of the BLR's data term, whichever action it took; ``"joint"`` scales the concatenation ``phi(s, .)`` over
    all actions to unit norm, as the authors' Atari code does (each ``phi(s, a)`` then has norm ~ ``1 / sqrt(|A|)``).

    :param observation_space: Observation space
    :param action_space: Action space
    :param features_extractor: Features extractor
    :param features_dim: Output dimension of the features extractor
    :param net_arch: Hidden layer sizes of the shared torso after the extractor (may be empty)
    :param phi_net_arch: Hidden layer sizes of the phi head
    :param reward_features_dim: d, the size of phi(s, a), psi(s, a) and w
    :param psi_init: Constant for the weights of the psi layer, or None for torch's default initialisation
    :param normalize_reward_features: ``False``: phi as the head outputs it; ``True``: each phi(s, a) scaled to unit
        L2 norm; ``"joint"``: phi(s, .) over all actions scaled to unit L2 norm
    :param shared_successor_features: ``psi(s, a) = ReLU(u_a) + ReLU(u_shared)`` (the authors' Atari head) instead
        of one linear map per action
    :param activation_fn: Activation function
    :param normalize_images: Whether to normalize images or not, dividing by 255.0 (True by default)
    :param reward_weights_init: Initial w: ``"zero"`` or ``"xavier"``
    :param reward_features_bias: Whether the linear layers of the phi head have biases
    """

    action_space: spaces.Discrete

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Discrete,
        features_extractor: BaseFeaturesExtractor,
        features_dim: int,
        net_arch: list[int],
        phi_net_arch: list[int],
        reward_features_dim: int,
        psi_init: float | None,
        normalize_reward_features: bool | Literal["joint"] = False,
        shared_successor_features: bool = False,
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_images: bool = True,
        reward_weights_init: Literal["zero", "xavier"] = "zero",
        reward_features_bias: bool = True,
    ) -> None:
        super().__init__(
            observation_space, action_space, features_extractor=features_extractor, normalize_images=normalize_images
        )
        if not isinstance(reward_features_bias, bool):
            raise ValueError(f"reward_features_bias must be True or False, got {reward_features_bias!r}")
        if reward_weights_init not in ("zero", "xavier"):
            raise ValueError(f"reward_weights_init must be 'zero' or 'xavier', got {reward_weights_init!r}")
        if reward_features_dim <= 0 or any(int(units) <= 0 for units in phi_net_arch):
            raise ValueError(
                f"SU needs positive layer sizes: got reward_features_dim={reward_features_dim} and phi_net_arch={phi_net_arch}"
            )
        if not (isinstance(normalize_reward_features, bool) or normalize_reward_features == "joint"):
            raise ValueError(f"normalize_reward_features must be False, True or 'joint', got {normalize_reward_features!r}")
        self.net_arch = net_arch
        self.phi_net_arch = phi_net_arch
        self.reward_features_dim = reward_features_dim
        self.psi_init = psi_init
        self.normalize_reward_features = normalize_reward_features
        self.shared_successor_features = shared_successor_features
        self.activation_fn = activation_fn
        self.features_dim = features_dim
        self.n_actions = int(action_space.n)
        if features_dim <= 0 or any(int(units) <= 0 for units in net_arch):
            raise ValueError(
                f"the SU torso needs positive layer sizes: got features_dim={features_dim} and net_arch={net_arch}"
            )
        torso_dim = net_arch[-1] if net_arch else features_dim
        # Like DQN's torso, every hidden layer (the last included) is followed by the activation.
        torso_layers = create_mlp(features_dim, net_arch[-1], net_arch[:-1], activation_fn) if net_arch else []
        self.torso = nn.Sequential(*torso_layers, activation_fn()) if net_arch else nn.Identity()
        width = self.n_actions * reward_features_dim
        self.reward_features_bias = reward_features_bias
        self.phi_net = nn.Sequential(
            *create_mlp(torso_dim, width, phi_net_arch, activation_fn, with_bias=reward_features_bias), nn.ReLU()
        )
        for layer in self.phi_net:
            if isinstance(layer, nn.Linear):
                nn.init.xavier_normal_(layer.weight)
                layer.weight.data.abs_()
        if shared_successor_features:
            self.psi_net = nn.Linear(torso_dim, width + reward_features_dim)
        else:
            self.psi_net = nn.Linear(torso_dim, width, bias=False)
        if psi_init is not None:
            nn.init.constant_(self.psi_net.weight, psi_init)
        self.reward_weights_init = reward_weights_init
        self.reward_weights = nn.Parameter(th.zeros(reward_features_dim))
        if reward_weights_init == "xavier":
            # w as the weight of a Linear(d, 1) layer, Xavier-uniform: U(-a, a) with a = sqrt(6 / (d + 1))
            nn.init.xavier_uniform_(self.reward_weights.data.view(1, -1))

    def features(self, obs: PyTorchObs) -> tuple[th.Tensor, th.Tensor]:
        """
        :param obs: Observation
        :return: ``(phi, psi)``, each of shape (N, |A|, d), from one pass of the torso
        """
        hidden = self.torso(self.extract_features(obs, self.features_extractor))
        shape = (-1, self.n_actions, self.reward_features_dim)
        phi = self.phi_net(hidden)
        if self.normalize_reward_features == "joint":
            phi = F.normalize(phi, dim=-1)
        phi = phi.view(shape)
        if self.normalize_reward_features is True:
            phi = F.normalize(phi, dim=-1)
        return phi, self._successor_head(hidden)

    def successor_features(self, obs: PyTorchObs) -> th.Tensor:
        """:return: psi(s, a) for every action, shape (N, |A|, d)"""
        return self._successor_head(self.torso(self.extract_features(obs, self.features_extractor)))

    def _successor_head(self, hidden: th.Tensor) -> th.Tensor:
        """:return: psi(s, a) from the torso's output, shape (N, |A|, d)"""
        if not self.shared_successor_features:
            return self.psi_net(hidden).view(-1, self.n_actions, self.reward_features_dim)
        parts = F.relu(self.psi_net(hidden)).view(-1, self.n_actions + 1, self.reward_features_dim)
        return parts[:, :-1] + parts[:, -1:]

    def forward(self, obs: PyTorchObs) -> th.Tensor:
        """:return: ``Q(s, a) = psi(s, a)^T w``, shape (N, |A|)"""
        return self.successor_features(obs) @ self.reward_weights

    def _predict(self, observation: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        return self(observation).argmax(dim=1).reshape(-1)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            dict(
                net_arch=self.net_arch,
                phi_net_arch=self.phi_net_arch,
                reward_features_dim=self.reward_features_dim,
                psi_init=self.psi_init,
                normalize_reward_features=self.normalize_reward_features,
                shared_successor_features=self.shared_successor_features,
                features_dim=self.features_dim,
                activation_fn=self.activation_fn,
                features_extractor=self.features_extractor,
                reward_weights_init=self.reward_weights_init,
                reward_features_bias=self.reward_features_bias,
            )
        )
        return data


class SUPosterior(nn.Module):
    """
    BLR state of w: a plain holder of tensors, all registered buffers (``.to(device)``, saved in ``policy.pth``).

    - ``gram`` (1, d, d), ``feature_target`` (1, d), ``counts`` (1,), all float64: the sufficient statistics
      ``sum phi phi^T``, ``sum phi r`` and n of the observed rewards, one "action" of :class:`blr.BLRStatistics`;
    - ``precision_cholesky`` (1, d, d), float64: Cholesky factor of ``Sigma^-1`` at the last draw;
    - ``thompson_noise`` (n, d): ``eps_i ~ N(0, covariance_scale * Sigma)`` of each environment's draw
      ``w~_i = w + eps_i`` (the noise, not the draw, is held: the draw follows w as it trains, as in the
      authors' code);
    - ``posterior_mean`` (1, d), float64: the BLR mean of w at the last draw (a diagnostic: the draws are centred on
      the SGD-trained w, as in the authors' code).

    :param features_dim: d
    """

    gram: th.Tensor
    feature_target: th.Tensor
    counts: th.Tensor
    precision_cholesky: th.Tensor
    thompson_noise: th.Tensor
    posterior_mean: th.Tensor

    def __init__(self, features_dim: int) -> None:
        super().__init__()
        self.features_dim = features_dim
        stats = blr.BLRStatistics(1, features_dim)
        self.register_buffer("gram", stats.gram)
        self.register_buffer("feature_target", stats.feature_target)
        # float64 like every other buffer (exact up to 2**53): code that treats a state dict as float tensors works,
        # and a saved Long buffer (older models) still loads, copied into this one.
        self.register_buffer("counts", stats.counts.to(th.float64))
        self.register_buffer("precision_cholesky", blr.prior_cholesky(1, features_dim, 1.0))
        self.register_buffer("thompson_noise", th.zeros(1, features_dim))
        self.register_buffer("posterior_mean", th.zeros(1, features_dim, dtype=th.float64))

    @property
    def n_samples(self) -> int:
        return self.thompson_noise.shape[0]

    def statistics(self) -> blr.BLRStatistics:
        """A :class:`blr.BLRStatistics` whose accumulators are this module's buffers (updates land in them)."""
        # Built on demand, not cached: ``.to(device)`` and loading replace the buffer tensors.
        return blr.BLRStatistics.of(self.gram, self.feature_target, self.counts)

    def reset(self, prior_variance: float, n_samples: int, covariance_scale: float) -> None:
        """Forget all observations: the prior ``N(0, prior_variance I)``, and ``n_samples`` fresh draws from it."""
        self.gram.zero_()
        self.feature_target.zero_()
        self.counts.zero_()
        self.precision_cholesky = blr.prior_cholesky(1, self.features_dim, prior_variance, self.gram.device)
        self.thompson_noise = th.zeros(n_samples, self.features_dim, device=self.gram.device)
        self.posterior_mean.zero_()
        self.resample(covariance_scale=covariance_scale)

    def refresh(self, prior_variance: float, noise_variance: float) -> th.Tensor:
        """
        Recompute ``precision_cholesky`` and ``posterior_mean`` from the statistics.

        :return: the BLR mean of w (float64, shape (d,))
        """
        mean, chol = blr.posterior(self.statistics(), prior_variance, noise_variance)
        self.precision_cholesky.copy_(chol)
        self.posterior_mean.copy_(mean)
        return mean[0]

    def draw_noise(self, n_samples: int, covariance_scale: float) -> th.Tensor:
        """``n_samples`` draws of ``eps ~ N(0, covariance_scale * Sigma)``, float64, shape (n_samples, d)."""
        zero = th.zeros(1, self.features_dim, dtype=th.float64, device=self.precision_cholesky.device)
        return blr.sample_weights(zero, self.precision_cholesky, n_samples, covariance_scale)[:, 0]

    def q_std(self, successor_features: th.Tensor) -> th.Tensor:
        """
        Posterior std of Q, ``sqrt(psi^T Sigma psi)``, with ``Sigma`` as of the last draw.

        :param successor_features: psi(s, a), shape (N, |A|, d)
        :return: float64, shape (N, |A|)
        """
        rows = successor_features.reshape(-1, self.features_dim)
        actions = th.zeros(rows.shape[0], dtype=th.long, device=rows.device)
        return blr.predictive_std(self.precision_cholesky, rows, actions).view(successor_features.shape[:-1])

    def resample(self, indices: list[int] | None = None, covariance_scale: float = 1.0) -> None:
        """
        Redraw the Thompson noise of every environment, or of ``indices`` only.

        :param indices: environments to redraw (default: all)
        :param covariance_scale: Factor on the posterior covariance
        """
        rows = list(range(self.n_samples)) if indices is None else indices
        self.thompson_noise[rows] = self.draw_noise(len(rows), covariance_scale).to(self.thompson_noise.dtype)

    def _load_from_state_dict(self, state_dict: dict[str, Any], prefix: str, *args: Any, **kwargs: Any) -> None:
        # The number of draws follows n_envs, which may differ between save and load: adopt the saved shape.
        saved = state_dict.get(prefix + "thompson_noise")
        if saved is not None and saved.shape != self.thompson_noise.shape:
            self.thompson_noise = th.empty_like(saved, device=self.thompson_noise.device)
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)


class SUQNetwork(BasePolicy):
    """
    SB3 ``QNetwork``'s interface over an :class:`SUNetwork`: ``Q(s) = psi(s, .)^T w``, shape (N, |A|).

    ``SUPolicy.q_net`` and ``q_net_target`` hold the policy's own networks (not copies), so code written for DQN's
    ``q_net`` sees the trained parameters. Built without ``su_net`` (as ``SUQNetwork.load`` does), it makes its own
    from the other arguments (those of :class:`SUNetwork`), so that ``q_net.save(path)`` and
    ``SUQNetwork.load(path)`` round-trip like SB3's ``QNetwork``.

    :param observation_space: Observation space
    :param action_space: Action space
    :param features_extractor: Features extractor
    :param features_dim: Output dimension of the features extractor
    :param net_arch: Hidden layer sizes of the shared torso after the extractor (may be empty)
    :param phi_net_arch: Hidden layer sizes of the phi head
    :param reward_features_dim: d, the size of phi(s, a), psi(s, a) and w
    :param psi_init: Constant for the weights of the psi layer, or None for torch's default initialisation
    :param normalize_reward_features: ``False``, ``True`` or ``"joint"`` (see :class:`SUNetwork`)
    :param shared_successor_features: The authors' Atari psi head (see :class:`SUNetwork`)
    :param activation_fn: Activation function
    :param normalize_images: Whether to normalize images or not, dividing by 255.0 (True by default)
    :param reward_weights_init: Initial w: ``"zero"`` or ``"xavier"`` (see :class:`SUNetwork`)
    :param reward_features_bias: Whether the linear layers of the phi head have biases (see :class:`SUPolicy`)
    :param su_net: The SU network to use (default: a new one from the arguments above)
    """

    action_space: spaces.Discrete

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Discrete,
        features_extractor: BaseFeaturesExtractor,
        features_dim: int,
        net_arch: list[int],
        phi_net_arch: list[int],
        reward_features_dim: int,
        psi_init: float | None,
        normalize_reward_features: bool | Literal["joint"] = False,
        shared_successor_features: bool = False,
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_images: bool = True,
        reward_weights_init: Literal["zero", "xavier"] = "zero",
        reward_features_bias: bool = True,
        su_net: SUNetwork | None = None,
    ) -> None:
        super().__init__(
            observation_space, action_space, features_extractor=features_extractor, normalize_images=normalize_images
        )
        if su_net is None:
            su_net = SUNetwork(
                observation_space,
                action_space,
                features_extractor,
                features_dim,
                net_arch,
                phi_net_arch,
                reward_features_dim,
                psi_init,
                normalize_reward_features,
                shared_successor_features,
                activation_fn,
                normalize_images,
                reward_weights_init,
                reward_features_bias,
            )
        self.su_net = su_net
        self.features_dim = su_net.features_dim
        self.net_arch = su_net.net_arch
        self.activation_fn = su_net.activation_fn

    @classmethod
    def over(cls, su_net: SUNetwork) -> "SUQNetwork":
        """The Q-network of an existing SU network (shared, not copied)."""
        return cls(**su_net._get_constructor_parameters(), su_net=su_net)

    def forward(self, obs: PyTorchObs) -> th.Tensor:
        """
        :param obs: Observation
        :return: The estimated Q-Value for each action.
        """
        return self.su_net(obs)

    def _predict(self, observation: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        return self(observation).argmax(dim=1).reshape(-1)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return self.su_net._get_constructor_parameters()


class SUPolicy(BasePolicy):
    """
    Policy of SU: online and target :class:`SUNetwork` and the posterior of w.

    The optimizer covers the online network (torso, phi, psi and w). ``deterministic=True`` acts greedily on
    ``psi^T w`` (the mean), ``deterministic=False`` greedily on the first Thompson draw ``psi^T (w + eps_0)``.

    :param observation_space: Observation space
    :param action_space: Action space
    :param lr_schedule: Learning rate schedule (could be constant)
    :param net_arch: Hidden layer sizes of the shared torso after the features extractor (default: none, phi and
        psi read the extractor's output, as in the authors' tabular code where both read the one-hot state)
    :param phi_net_arch: Hidden layer sizes of the phi head (default: ``[reward_features_dim]``, the authors' tabular
        ``state -> ReLU(d) -> ReLU(d |A|)``)
    :param reward_features_dim: d (20 in the authors' Deep Sea settings)
    :param psi_init: Constant initial weight of the psi layer (1 in the authors' tabular code), None for torch's default
    :param normalize_reward_features: ``True``: scale each phi(s, a) to unit L2 norm; ``"joint"``: scale phi(s, .)
        over all actions to unit L2 norm, as the authors' Atari code; ``False``: no scaling, as their tabular code
        (the default)
    :param shared_successor_features: ``psi(s, a) = ReLU(u_a) + ReLU(u_shared)`` with a part shared by all actions,
        the authors' Atari head (default: one linear map per action, their tabular head)
    :param activation_fn: Activation function
    :param features_extractor_class: Features extractor to use.
    :param features_extractor_kwargs: Keyword arguments to pass to the features extractor.
    :param normalize_images: Whether to normalize images or not, dividing by 255.0 (True by default)
    :param optimizer_class: The optimizer to use, ``th.optim.Adam`` by default
    :param optimizer_kwargs: Additional keyword arguments, excluding the learning rate, to pass to the optimizer.
        Adam and AdamW run torch's fused implementation unless these set ``fused`` or ``foreach``.
    :param reward_weights_init: Initial w: ``"zero"`` (the authors' tabular code, the default) or ``"xavier"``
        (Xavier-uniform, their Atari code). Zero measured ahead: median episodes to solve Deep Sea N = 10 / 14 / 18
        140 / 400 / 250 against 250 / 250 / 400, CartPole-v1 return after 2e4 steps 218 against 125 (medians over
        3 and 5 seeds, ``benchmarks/results/su_weights_init``). With every reward 0, w = 0 is a fixed point and
        phi does not train until a reward arrives.
    :param reward_features_bias: Whether the linear layers of the phi head have biases (True, as the authors' code).
        On one-hot states the biases are the only parameters of the head's first layer that every state shares, and
        with the output layer's they move the features of every state, visited or not, whenever the reward
        regression moves: fitting noisy rewards of the visited states then switches off the ReLU features of the
        unvisited ones, which take their posterior variance with them. False leaves an unvisited state's features
        to the shared weights alone.
    """

    su_net: SUNetwork
    su_net_target: SUNetwork
    posterior: SUPosterior

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Discrete,
        lr_schedule: Schedule,
        net_arch: list[int] | None = None,
        phi_net_arch: list[int] | None = None,
        reward_features_dim: int = 20,
        psi_init: float | None = 1.0,
        normalize_reward_features: bool | Literal["joint"] = False,
        shared_successor_features: bool = False,
        activation_fn: type[nn.Module] = nn.ReLU,
        features_extractor_class: type[BaseFeaturesExtractor] = FlattenExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        reward_weights_init: Literal["zero", "xavier"] = "zero",
        reward_features_bias: bool = True,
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
        self.net_arch = [] if net_arch is None else net_arch
        self.phi_net_arch = [reward_features_dim] if phi_net_arch is None else phi_net_arch
        self.activation_fn = activation_fn
        self.net_args = {
            "observation_space": self.observation_space,
            "action_space": self.action_space,
            "net_arch": self.net_arch,
            "phi_net_arch": self.phi_net_arch,
            "reward_features_dim": reward_features_dim,
            "psi_init": psi_init,
            "normalize_reward_features": normalize_reward_features,
            "shared_successor_features": shared_successor_features,
            "activation_fn": self.activation_fn,
            "normalize_images": normalize_images,
            "reward_weights_init": reward_weights_init,
            "reward_features_bias": reward_features_bias,
        }
        self._build(lr_schedule)

    def _build(self, lr_schedule: Schedule) -> None:
        self.su_net = self.make_su_net()
        self.su_net_target = self.make_su_net()
        self.su_net_target.load_state_dict(self.su_net.state_dict())
        self.su_net_target.set_training_mode(False)
        self.posterior = SUPosterior(self.su_net.reward_features_dim).to(self.device)
        # A tuple is not registered as a submodule, so the state dict (the file format) keeps one copy of each tensor.
        self._q_networks = (SUQNetwork.over(self.su_net), SUQNetwork.over(self.su_net_target))
        optimizer_kwargs = dict(self.optimizer_kwargs)
        if self.optimizer_class in (th.optim.Adam, th.optim.AdamW) and not {"fused", "foreach"} & optimizer_kwargs.keys():
            # One fused kernel per step: SU's two heads of d |A| outputs (~1.5x DQN's parameters on the MinAtar torso)
            # made Adam's per-tensor passes the largest extra cost of its CPU gradient step. Same update up to rounding.
            optimizer_kwargs["fused"] = True
        self.optimizer = self.optimizer_class(  # type: ignore[call-arg]
            self.su_net.parameters(), lr=lr_schedule(1), **optimizer_kwargs
        )

    @property
    def q_net(self) -> SUQNetwork:
        """Online Q-network ``psi^T w`` (what ``predict(deterministic=True)`` uses)."""
        return self._q_networks[0]

    @property
    def q_net_target(self) -> SUQNetwork:
        """Target Q-network ``psi_target^T w_target``."""
        return self._q_networks[1]

    def make_su_net(self) -> SUNetwork:
        # Make sure we always have separate networks for features extractors etc
        net_args = self._update_features_extractor(self.net_args, features_extractor=None)
        return SUNetwork(**net_args).to(self.device)

    def forward(self, obs: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        return self._predict(obs, deterministic=deterministic)

    def _predict(self, obs: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        """
        Greedy actions on the mean ``psi^T w`` (``deterministic``) or on the Thompson draws: with one row per
        environment (``n_envs`` rows), row i acts on environment i's draw, as when acting in ``learn``; any other
        number of rows acts on environment 0's draw.
        """
        if deterministic:
            return self.su_net(obs).argmax(dim=1).reshape(-1)
        noise = self.posterior.thompson_noise
        n_rows = (next(iter(obs.values())) if isinstance(obs, dict) else obs).shape[0]
        return self.thompson_actions(obs, noise if n_rows == noise.shape[0] else noise[:1])[0]

    def thompson_actions(
        self, obs: PyTorchObs, noise: th.Tensor, with_mean_actions: bool = False
    ) -> tuple[th.Tensor, th.Tensor | None, th.Tensor]:
        """
        Greedy actions on ``psi^T (w + eps)``, ties broken at random, from one pass, which also gives the reward
        features of the chosen actions (what the BLR observes for this step).

        :param obs: Observations, N rows
        :param noise: eps, shape (1, d) shared by every row, or (N, d): row i acts on ``w + noise[i]``
        :param with_mean_actions: also return the greedy actions on the mean ``psi^T w`` (same pass)
        :return: ``(thompson_actions, mean_actions or None, reward_features)``, shapes (N,), (N,) and (N, d)
        """
        phi, psi = self.su_net.features(obs)
        weights = self.su_net.reward_weights
        sampled = (psi @ (weights + noise).unsqueeze(-1)).squeeze(-1)
        actions = random_argmax(sampled)
        mean_actions = (psi @ weights).argmax(dim=1) if with_mean_actions else None
        return actions, mean_actions, phi[th.arange(phi.shape[0], device=phi.device), actions]

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            dict(
                net_arch=self.net_args["net_arch"],
                phi_net_arch=self.net_args["phi_net_arch"],
                reward_features_dim=self.net_args["reward_features_dim"],
                psi_init=self.net_args["psi_init"],
                normalize_reward_features=self.net_args["normalize_reward_features"],
                shared_successor_features=self.net_args["shared_successor_features"],
                activation_fn=self.net_args["activation_fn"],
                reward_weights_init=self.net_args["reward_weights_init"],
                reward_features_bias=self.net_args["reward_features_bias"],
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
        self.su_net.set_training_mode(mode)
        self.training = mode


MlpPolicy = SUPolicy


class CnnPolicy(SUPolicy):
    """
    Policy class for SU when using images as input: :class:`SUPolicy` with the Nature CNN as features extractor and
    torch's default initialisation of psi (a constant ``psi_init`` suits one-hot states, not 512 CNN features).
    Takes the parameters of :class:`SUPolicy`.
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Discrete,
        lr_schedule: Schedule,
        *,
        features_extractor_class: type[BaseFeaturesExtractor] = NatureCNN,
        psi_init: float | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(
            observation_space,
            action_space,
            lr_schedule,
            features_extractor_class=features_extractor_class,
            psi_init=psi_init,
            **kwargs,
        )


class MultiInputPolicy(SUPolicy):
    """
    Policy class for SU when using dict observations as input: :class:`SUPolicy` with SB3's ``CombinedExtractor`` and
    torch's default initialisation of psi. Takes the parameters of :class:`SUPolicy`.
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Discrete,
        lr_schedule: Schedule,
        *,
        features_extractor_class: type[BaseFeaturesExtractor] = CombinedExtractor,
        psi_init: float | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(
            observation_space,
            action_space,
            lr_schedule,
            features_extractor_class=features_extractor_class,
            psi_init=psi_init,
            **kwargs,
        )
