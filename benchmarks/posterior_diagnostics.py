"""
Inspect a trained BDQN model's posterior and how it acts (the figures of docs/guide/tuning.md).

Prints, per action, the prior's share of the posterior precision trace (``posterior/prior_share``) and the norm of
the posterior mean; then plays ``--episodes`` episodes greedily on the posterior mean and on Thompson draws
(redrawn at each episode start, and every ``--resample-every`` steps if given) and reports the return, the
action frequencies, how often the draw's action differs from the mean's, the median gap between the two best
mean Q-values and the median predictive std ``sqrt(phi^T Xi_a phi)``.

Usage: python benchmarks/posterior_diagnostics.py MODEL.zip --env MinAtar/Breakout-v1 [--episodes 30]
       [--resample-every 100] [--seed 0]
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np
import torch as th

from sb3_bdqn import BDQN
from sb3_bdqn.common import blr
from sb3_bdqn.common.wrappers import MinAtarWrapper
from sb3_bdqn.zoo import register_envs


def play(model: BDQN, env: gym.Env, mode: str, episodes: int, resample_every: int | None, seed: int) -> None:
    head = model.policy.blr_head
    returns, actions, disagree, gaps, stds = [], [], [], [], []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        model.resample_weights()
        done, episode_return, step = False, 0.0, 0
        while not done:
            step += 1
            if resample_every and step % resample_every == 0:
                model.resample_weights()
            with th.no_grad():
                features = model.policy.feature_net(th.as_tensor(obs[None], device=model.device).float())
                q_mean = head.q_values(features, head.posterior_mean)[0].cpu().numpy()
                q_draw = head.q_values(features, head.thompson_weights[0])[0].cpu().numpy()
                all_actions = th.arange(len(q_mean), device=model.device)
                stds.append(
                    blr.predictive_std(head.precision_cholesky, features.expand(len(q_mean), -1), all_actions).mean().item()
                )
            action = int((q_mean if mode == "mean" else q_draw).argmax())
            actions.append(action)
            disagree.append(q_mean.argmax() != q_draw.argmax())
            top_two = np.sort(q_mean)[-2:]
            gaps.append(top_two[1] - top_two[0])
            obs, reward, terminated, truncated, _ = env.step(action)
            episode_return += float(reward)
            done = terminated or truncated
        returns.append(episode_return)
    frequencies = np.bincount(actions, minlength=head.n_actions) / len(actions)
    print(
        f"{mode:>8}: return {np.mean(returns):.1f} ± {np.std(returns):.1f} | action frequencies "
        f"{np.round(frequencies, 3).tolist()} | draw != mean action {np.mean(disagree):.2f} | "
        f"median Q-gap {np.median(gaps):.3f} | median predictive std {np.median(stds):.3f}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("model", help="a saved BDQN model (.zip)")
    parser.add_argument("--env", required=True, help="gymnasium id (MinAtar ids get sb3_bdqn.common.wrappers.MinAtarWrapper)")
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--resample-every", type=int, default=None, help="also redraw W every N steps")
    parser.add_argument("--seed", type=int, default=0, help="first episode seed; also seeds the Thompson draws")
    args = parser.parse_args()

    th.set_num_threads(1)
    th.manual_seed(args.seed)
    register_envs(args.env)
    env = gym.make(args.env)
    if args.env.startswith("MinAtar/"):
        env = MinAtarWrapper(env)
    model = BDQN.load(args.model, buffer_size=1, device="cpu")
    head = model.policy.blr_head
    chol = head.precision_cholesky
    prior_trace = head.features_dim / model.prior_variance
    shares = [prior_trace / float((chol[a] @ chol[a].T).trace()) for a in range(head.n_actions)]
    print(f"{args.model}: prior_variance {model.prior_variance}, d {head.features_dim}")
    print(f"prior share per action {np.round(shares, 3).tolist()}")
    print(f"posterior mean norm per action {np.round(head.posterior_mean.norm(dim=-1).double().cpu().numpy(), 3).tolist()}")
    for mode in ("mean", "thompson"):
        play(model, env, mode, args.episodes, args.resample_every, args.seed)


if __name__ == "__main__":
    main()
