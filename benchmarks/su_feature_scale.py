"""
One SU run with a hyperparams/su.yml preset (through the zoo's ExperimentManager, as train.py builds it) and optional
overrides, printing every ``--every`` steps the scales that SU's model leaves free: ``r ~ phi^T w`` is unchanged by
``phi -> c phi, w -> w / c``, and psi and the BLR's ``Sigma`` follow phi's scale. On 256 replay samples: mean
norms of phi(s, a), psi(s, a) and of w, mean Q and the mean gap between the best and worst action, the posterior
std of Q, and the mean training return of the last 100 episodes. The probe behind ``normalize_reward_features`` in
the MinAtar / Atari presets (docs/guide/tuning.md).

    python benchmarks/su_feature_scale.py --env MinAtar/Breakout-v1 --seed 100 -n 150000
    python benchmarks/su_feature_scale.py --env MinAtar/Breakout-v1 --seed 100 -n 150000 \
        policy_kwargs="dict(features_extractor_class=sb3_bdqn.common.torch_layers.MinAtarCNN, net_arch=[], phi_net_arch=[], \
        reward_features_dim=64, psi_init=None, normalize_reward_features=False)"

Overrides are the zoo's ``--hyperparams`` (name=python expression).
"""

import argparse
import tempfile

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

import sb3_bdqn
from sb3_bdqn import SU
from sb3_bdqn.zoo import hyperparams_file, register_algos, register_envs
from sb3_bdqn.zoo.train import _experiment_manager_class


class ScaleLog(BaseCallback):
    def __init__(self, every: int) -> None:
        super().__init__()
        self.every = every

    def _on_training_start(self) -> None:
        print("   steps  return(100 ep)     |phi|     |psi|       |w|    mean Q  best-worst Q  std of Q")

    def _on_step(self) -> bool:
        model = self.model
        assert isinstance(model, SU)
        if self.num_timesteps % self.every != 0 or model.replay_buffer is None or model.replay_buffer.size() < 256:
            return True
        data = model.replay_buffer.sample(256)
        with th.no_grad():
            phi, psi = model.su_net.features(data.observations)
            q_values = psi @ model.su_net.reward_weights
            q_std = model.policy.posterior.q_std(psi)
        returns = [info["r"] for info in model.ep_info_buffer or []]
        gap = (q_values.max(dim=1).values - q_values.min(dim=1).values).mean()
        print(
            f"{self.num_timesteps:8d}  {np.mean(returns) if returns else float('nan'):14.2f}  "
            f"{phi.norm(dim=-1).mean():8.3g}  {psi.norm(dim=-1).mean():8.3g}  {model.su_net.reward_weights.norm():8.3g}  "
            f"{q_values.mean():8.3g}  {gap:12.3g}  {q_std.mean():8.3g}",
            flush=True,
        )
        return True


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="MinAtar/Breakout-v1")
    parser.add_argument("--seed", type=int, default=100)
    parser.add_argument("-n", "--n-timesteps", type=float, default=150_000)
    parser.add_argument("--every", type=int, default=10_000, help="report period in steps")
    parser.add_argument("overrides", nargs="*", help="preset overrides as name=python_expression (the zoo's -params)")
    args = parser.parse_args()
    th.set_num_threads(1)
    register_algos(strict=True)
    register_envs(args.env)
    # the names the presets' expressions use
    overrides = {
        name: eval(value, {"th": th, "sb3_bdqn": sb3_bdqn}) for name, value in (o.split("=", 1) for o in args.overrides)
    }
    with tempfile.TemporaryDirectory() as log_folder:
        manager = _experiment_manager_class()(
            argparse.Namespace(), "su", args.env, log_folder, eval_freq=-1, verbose=0, seed=args.seed,
            config=str(hyperparams_file("su")), hyperparams=overrides, n_timesteps=int(args.n_timesteps),
        )  # fmt: skip
        model, _ = manager.setup_experiment()
        print(f"SU on {args.env}, seed {args.seed}, policy_kwargs {model.policy_kwargs}")
        model.learn(int(args.n_timesteps), callback=ScaleLog(args.every))


if __name__ == "__main__":
    main()
