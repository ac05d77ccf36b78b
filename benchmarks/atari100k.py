"""
Atari 100k: the final models' evaluation and the report against the published agents.

    python benchmarks/atari100k.py evaluate OUT [--episodes 100] [--jobs 2] [--device cuda]   # finished runs of OUT
    python benchmarks/atari100k.py report OUT [OUT ...]              # per-game table and human-normalised aggregates
    python benchmarks/atari100k.py curves OUT --output curves.png    # learning curves of the training games
    python benchmarks/atari100k.py actions OUT [--games 3]            # what the final models' greedy play does
    python benchmarks/atari100k.py training OUT [--window 10]         # first, last and best training games per run
    python benchmarks/atari100k.py features OUT [--steps 1500]        # how many directions the Q-head's features span

``evaluate`` plays each final model (the zoo's ``<ENV>.zip`` in ``OUT/logs/<algo>/<run>/``) for ``--episodes`` whole
games, or as many as end within ``--max-steps`` agent steps (``final_eval.csv`` says how many), greedily
(``deterministic=True``: DQN without epsilon, BDQN on its posterior mean, SU on ``psi^T w``), through the training
wrappers (SB3's ``make_atari_env`` and 4 stacked frames); the score of a game is its Monitor's return under the
wrappers: unclipped, over all lives. Scores go to ``OUT/final_eval.csv``, one row per
run (a rerun skips the runs already there, so models can be evaluated as their runs finish); ``--jobs`` plays that
many runs at a time, one process each (with ``OMP_NUM_THREADS=1``, one per core).

``report`` prints, per game, each algorithm's mean and per-seed scores beside the published random, human, DER,
DrQ(eps) and SPR means, and the human-normalised IQM, median and mean with 95% stratified-bootstrap CIs (rliable)
over the games present, for our runs and for the published per-run scores restricted to the same games
(``benchmarks/results/atari100k/published``: 100 runs per game and agent), plus each run's wall-clock and
environment steps per second.

``curves`` draws, per game, each run's training-game scores (the Monitor's, as rl-zoo3's ``plot_train`` reads them:
unclipped, whole games, Thompson or epsilon-greedy play) against the Monitor's frames / 4 (the agent steps, plus the
frames of the resets' no-ops and FIRE presses), as a rolling mean over ``--window`` games.

``training`` prints, per finished run, the number of training games (the same Monitor files as ``curves``), the mean
score of the first and of the last ``--window`` of them, and the best rolling mean of ``--window`` games with the
frames / 4 at which its last game ended.

``actions`` plays each final model still on the machine for ``--games`` greedy games and prints how many distinct
actions it took, its most frequent action and share, and the mean gap between its two best Q-values: a policy that
plays one action whatever the state scores the same in every game.

``features`` feeds each final model still on the machine the states of ``--steps`` uniformly random steps (seeded)
and prints how many distinct greedy actions it takes there (and its most frequent one's share), and the participation
ratio of the centred features its last linear layer reads (DQN: the penultimate layer; BDQN: phi(x), the BLR's
input; SU: the reward features phi(s,a) and the successor features psi(s,a)), PR: ``(sum l)^2 / sum l^2`` over the
eigenvalues ``l`` of their covariance, 1 when they vary along one direction, the dimension when along all equally.
"""

import argparse
import csv
import json
import multiprocessing
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np

PUBLISHED = Path(__file__).parent / "results" / "atari100k" / "published"
#: Random and human scores (github.com/eloialonso/iris, results/data/{RANDOM,HUMAN}.json)
RANDOM_HUMAN = {
    "Alien": (227.8, 7127.7),
    "Assault": (222.4, 742.0),
    "Boxing": (0.1, 12.1),
    "Breakout": (1.7, 30.5),
    "Freeway": (0.0, 29.6),
    "Frostbite": (65.2, 4334.7),
    "MsPacman": (307.3, 6951.6),
    "Pong": (-20.7, 14.6),
    "Qbert": (163.9, 13455.0),
    "RoadRunner": (11.5, 7845.0),
}
PUBLISHED_AGENTS = {"DER": "DER.json", "DrQ(eps)": "DrQ_eps.json", "SPR": "SPR.json"}
EVAL_COLUMNS = (
    "algo",
    "game",
    "env_id",
    "seed",
    "run",
    "episodes",
    "mean",
    "std",
    "scores",
    "eval_steps",
    "eval_wall_clock_s",
)


#: AtariWrapper's frame skip in every preset of hyperparams/atari100k
FRAME_SKIP = 4


def game_of(env_id: str) -> str:
    """``AlienNoFrameskip-v4`` -> ``Alien``."""
    return env_id.split("NoFrameskip")[0]


def finished_runs(out: Path) -> list[dict[str, str]]:
    """
    The finished runs of a sweep, from the markers (``result.json``) the harness leaves in ``OUT/logs/<algo>/<run>/``
    as each run finishes: algo, env id, seed and budget from the run's command, its wall-clock and folder.
    """
    runs = []
    for marker in sorted(out.glob("logs/*/*/result.json")):
        result = json.loads(marker.read_text())
        command = result["command"]
        value = {flag: command[command.index(flag) + 1] for flag in ("--algo", "--env", "--seed", "-n")}
        runs.append(
            {
                "algo": value["--algo"],
                "env_id": value["--env"],
                "seed": value["--seed"],
                "budget": value["-n"],
                "wall_clock_s": str(result["wall_clock_s"]),
                "run_dir": str(marker.parent),
            }
        )
    return runs


def read_final_evals(out: Path) -> dict[tuple[str, str, int], dict[str, str]]:
    path = out / "final_eval.csv"
    if not path.exists():
        return {}
    with open(path) as file:
        return {(row["algo"], row["env_id"], int(row["seed"])): row for row in csv.DictReader(file)}


def play(model: Any, env: Any, episodes: int, max_steps: int) -> tuple[list[float], int]:
    """
    Greedy games of ``model`` until ``episodes`` have ended or ``max_steps`` agent steps were taken (a game cut by
    that budget is not counted); a game's score is its Monitor's return: unclipped, over all lives.

    :return: the scores and the agent steps taken
    """
    scores: list[float] = []
    steps = 0
    obs = env.reset()
    while len(scores) < episodes and steps < max_steps:
        action, _ = model.predict(obs, deterministic=True)
        obs, _, _, infos = env.step(action)
        steps += 1
        if "episode" in infos[0]:
            scores.append(float(infos[0]["episode"]["r"]))
    return scores, steps


def load_final_model(run: dict[str, str], device: str) -> tuple[Any, Any]:
    """A finished run's final model and its evaluation env: the training wrappers, seeded apart from training."""
    import ale_py
    import gymnasium as gym
    from rl_zoo3.utils import ALGOS
    from stable_baselines3.common.env_util import make_atari_env
    from stable_baselines3.common.vec_env import VecFrameStack

    from sb3_bdqn.zoo.registration import register_algos

    register_algos()
    gym.register_envs(ale_py)
    env = VecFrameStack(make_atari_env(run["env_id"], n_envs=1, seed=10**6 + int(run["seed"])), n_stack=4)
    model_path = Path(run["run_dir"]) / f"{run['env_id']}.zip"
    return ALGOS[run["algo"]].load(model_path, env=env, device=device, buffer_size=1), env


def evaluate_run(run: dict[str, str], episodes: int, max_steps: int, device: str) -> dict[str, Any] | None:
    """Play one finished run's final model (see :func:`play`); its ``final_eval.csv`` row, or None without a model."""
    folder = Path(run["run_dir"])
    model_path = folder / f"{run['env_id']}.zip"
    if not model_path.exists():
        print(f"skipped {run['algo']} {run['env_id']} seed {run['seed']}: no final model at {model_path}")
        return None
    model, env = load_final_model(run, device)
    start = time.perf_counter()
    scores, steps = play(model, env, episodes, max_steps)
    elapsed = time.perf_counter() - start
    env.close()
    return {
        "algo": run["algo"],
        "game": game_of(run["env_id"]),
        "env_id": run["env_id"],
        "seed": run["seed"],
        "run": folder.name,
        "episodes": len(scores),
        "mean": float(np.mean(scores)),
        "std": float(np.std(scores)),
        "scores": json.dumps(scores),
        "eval_steps": steps,
        "eval_wall_clock_s": round(elapsed, 1),
    }


def evaluate(out: Path, episodes: int, max_steps: int, device: str = "auto", jobs: int = 1) -> None:
    """
    Play every finished, not yet evaluated run's final model for ``episodes`` games and append its scores, ``jobs``
    runs at a time (one process each; each run's games are seeded by the run, so ``jobs`` does not change them).
    """
    done = read_final_evals(out)
    pending = [run for run in finished_runs(out) if (run["algo"], run["env_id"], int(run["seed"])) not in done]
    path = out / "final_eval.csv"
    with ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = [pool.submit(evaluate_run, run, episodes, max_steps, device) for run in pending]
        for future in as_completed(futures):
            row = future.result()
            if row is None:
                continue
            new_file = not path.exists()
            with open(path, "a", newline="") as file:
                writer = csv.DictWriter(file, fieldnames=EVAL_COLUMNS)
                if new_file:
                    writer.writeheader()
                writer.writerow(row)
            key = (row["algo"], row["env_id"], int(row["seed"]))
            print(
                f"{key}: {row['mean']:.1f} +/- {row['std']:.1f} over {row['episodes']} games, {row['eval_steps']} steps"
                f" ({row['eval_wall_clock_s']:.0f} s)",
                flush=True,
            )


def greedy_actions(out: Path, games: int, max_steps: int, device: str = "auto") -> None:
    """
    How each final model of ``out`` plays greedily over ``games`` games (the evaluation's seeds): how many distinct
    actions it takes, the share of its most frequent one, and the mean gap between its best and second-best Q-value
    (``policy.q_net``: DQN's Q, BDQN's posterior mean, SU's ``psi^T w``) over the states it visits.
    """
    import torch as th

    header = (
        "| algo | game | seed | games | mean score | agent steps | distinct actions | most frequent action (share) | Q gap |"
    )
    print(header)
    print("|---|---|---|---|---|---|---|---|---|")
    for run in finished_runs(out):
        model_path = Path(run["run_dir"]) / f"{run['env_id']}.zip"
        if not model_path.exists():
            continue
        model, env = load_final_model(run, device)
        meanings = env.envs[0].unwrapped.get_action_meanings()
        counts = np.zeros(env.action_space.n, dtype=int)
        gaps: list[float] = []
        scores: list[float] = []
        obs, steps = env.reset(), 0
        while len(scores) < games and steps < max_steps:
            with th.no_grad():
                q_values = model.policy.q_net(model.policy.obs_to_tensor(obs)[0])[0].cpu().numpy()
            action = int(q_values.argmax())
            counts[action] += 1
            gaps.append(float(np.diff(np.sort(q_values)[-2:])[0]))
            obs, _, _, infos = env.step(np.array([action]))
            steps += 1
            if "episode" in infos[0]:
                scores.append(float(infos[0]["episode"]["r"]))
        top = int(counts.argmax())
        print(
            f"| {run['algo']} | {game_of(run['env_id'])} | {run['seed']} | {len(scores)} | {np.mean(scores):.1f} | {steps} | "
            f"{int((counts > 0).sum())} "
            f"of {len(counts)} | {meanings[top]} ({counts[top] / steps:.2f}) | {np.mean(gaps):.4f} |",
            flush=True,
        )
        env.close()


def participation_ratio(features: np.ndarray) -> float:
    """``(sum l)^2 / sum l^2`` over the eigenvalues of the covariance of ``features`` (rows: samples, last axis: dims)."""
    rows = features.reshape(-1, features.shape[-1]).astype(np.float64)
    eigenvalues = np.linalg.eigvalsh(np.cov(rows, rowvar=False))
    return float(eigenvalues.sum() ** 2 / np.square(eigenvalues).sum())


def head_features(model: Any, obs: Any) -> dict[str, Any]:
    """The features the Q-values' last linear layer reads: ``{name: tensor}`` (SU: phi and psi)."""
    q_net = model.policy.q_net
    if hasattr(model.policy, "su_net"):
        phi, psi = model.policy.su_net.features(obs)
        return {"phi(s,a)": phi, "psi(s,a)": psi}
    if hasattr(q_net, "feature_net"):
        return {"phi(x)": q_net.feature_net(obs)}
    return {"penultimate": q_net.q_net[:-1](q_net.extract_features(obs, q_net.features_extractor))}


def feature_directions(out: Path, steps: int, device: str = "auto") -> None:
    """Greedy actions and feature directions of each final model of ``out`` on ``steps`` random-play states."""
    import torch as th

    print("| algo | game | seed | states | distinct greedy actions | most frequent (share) | features dim: PR |")
    print("|---|---|---|---|---|---|---|")
    for run in finished_runs(out):
        if not (Path(run["run_dir"]) / f"{run['env_id']}.zip").exists():
            continue
        model, env = load_final_model(run, device)
        rng = np.random.default_rng(int(run["seed"]))
        obs, states = env.reset(), []
        for _ in range(steps):
            states.append(obs[0])
            obs, _, _, _ = env.step(rng.integers(env.action_space.n, size=1))
        env.close()
        with th.no_grad():
            batch = model.policy.obs_to_tensor(np.stack(states))[0]
            greedy = model.policy.q_net(batch).argmax(dim=1).cpu().numpy()
            features = {name: value.cpu().numpy() for name, value in head_features(model, batch).items()}
        counts = np.bincount(greedy, minlength=env.action_space.n)
        meanings = env.envs[0].unwrapped.get_action_meanings()
        directions = "; ".join(
            f"{name} {value.shape[-1]}: {participation_ratio(value):.1f}" for name, value in features.items()
        )
        print(
            f"| {run['algo']} | {game_of(run['env_id'])} | {run['seed']} | {steps} | {int((counts > 0).sum())} of "
            f"{len(counts)} | {meanings[int(counts.argmax())]} ({counts.max() / steps:.2f}) | {directions} |",
            flush=True,
        )


def human_normalised(scores: np.ndarray, games: Sequence[str]) -> np.ndarray:
    """(runs, games) raw scores -> human-normalised, (score - random) / (human - random)."""
    random = np.array([RANDOM_HUMAN[game][0] for game in games])
    human = np.array([RANDOM_HUMAN[game][1] for game in games])
    return (scores - random) / (human - random)


def aggregates(score_dict: dict[str, np.ndarray], reps: int) -> dict[str, dict[str, tuple[float, float, float]]]:
    """IQM, median and mean of each (runs, games) matrix with rliable's 95% stratified-bootstrap CIs."""
    from rliable import metrics

    from sb3_bdqn.zoo.benchmark import interval_estimates

    def aggregate(scores: np.ndarray) -> np.ndarray:
        return np.array([metrics.aggregate_iqm(scores), metrics.aggregate_median(scores), metrics.aggregate_mean(scores)])

    estimates = {}
    for name, scores in score_dict.items():
        # one seeded bootstrap per agent: an agent's intervals do not depend on the agents reported beside it
        points, intervals = interval_estimates({name: scores}, aggregate, reps)
        estimates[name] = {
            metric: (float(points[name][index]), float(intervals[name][0, index]), float(intervals[name][1, index]))
            for index, metric in enumerate(("IQM", "median", "mean"))
        }
    return estimates


def report(outs: Sequence[Path], reps: int) -> None:
    evals: dict[tuple[str, str, int], dict[str, str]] = {}
    runs: dict[tuple[str, str, int], dict[str, str]] = {}
    for out in outs:
        evals.update(read_final_evals(out))
        runs.update({(row["algo"], row["env_id"], int(row["seed"])): row for row in finished_runs(out)})
    algos = sorted({algo for algo, _, _ in evals})
    games = sorted({game_of(env_id) for _, env_id, _ in evals})
    env_ids = {game_of(env_id): env_id for _, env_id, _ in evals}
    published = {name: json.loads((PUBLISHED / file).read_text()) for name, file in PUBLISHED_AGENTS.items()}

    header = ["game", "random", "human", *PUBLISHED_AGENTS, *(f"{algo} mean (per seed)" for algo in algos)]
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for game in games:
        cells = [game, f"{RANDOM_HUMAN[game][0]:g}", f"{RANDOM_HUMAN[game][1]:g}"]
        cells += [f"{np.mean(published[name][game]):.1f}" if game in published[name] else "-" for name in PUBLISHED_AGENTS]
        for algo in algos:
            seeds = sorted(seed for a, env_id, seed in evals if a == algo and env_id == env_ids[game])
            values = [float(evals[algo, env_ids[game], seed]["mean"]) for seed in seeds]
            cells.append(f"{np.mean(values):.1f} ({', '.join(f'{v:.1f}' for v in values)})" if values else "-")
        print("| " + " | ".join(cells) + " |")

    score_dict: dict[str, np.ndarray] = {}
    for algo in algos:
        seeds = sorted({seed for a, _, seed in evals if a == algo})
        complete = [s for s in seeds if all((algo, env_ids[game], s) in evals for game in games)]
        if complete:
            raw = np.array([[float(evals[algo, env_ids[game], s]["mean"]) for game in games] for s in complete])
            score_dict[f"{algo} ({len(complete)} seeds)"] = human_normalised(raw, games)
    for name in PUBLISHED_AGENTS:
        if all(game in published[name] for game in games):
            raw = np.array([published[name][game] for game in games]).T  # (runs, games)
            score_dict[f"{name} (published, {raw.shape[0]} runs)"] = human_normalised(raw, games)
    print(f"\nHuman-normalised aggregates over {len(games)} games ({', '.join(games)}), 95% stratified-bootstrap CIs:\n")
    print("| agent | IQM | median | mean |")
    print("|---|---|---|---|")
    for name, estimates in aggregates(score_dict, reps).items():
        print(f"| {name} | " + " | ".join(f"{p:.3f} [{low:.3f}, {high:.3f}]" for p, low, high in estimates.values()) + " |")

    print(
        "\n| algo | game | seed | final evaluation: mean [95% CI of the mean], games | training wall-clock (s, with its "
        "evaluations) | training env steps/s | final evaluation (s) |"
    )
    print("|---|---|---|---|---|---|---|")
    for (algo, env_id, seed), row in sorted(runs.items()):
        wall = float(row["wall_clock_s"])
        final = evals.get((algo, env_id, seed))
        if final is None:
            summary, evaluation = "-", "-"
        else:
            scores = np.array(json.loads(final["scores"]))
            half = 1.96 * scores.std(ddof=1) / np.sqrt(len(scores)) if len(scores) > 1 else float("nan")
            summary = f"{scores.mean():.1f} [{scores.mean() - half:.1f}, {scores.mean() + half:.1f}], {len(scores)}"
            evaluation = final["eval_wall_clock_s"]
        print(
            f"| {algo} | {game_of(env_id)} | {seed} | {summary} | {wall:.0f} | {float(row['budget']) / wall:.1f} | "
            f"{evaluation} |"
        )

    # whole runs of the same game and seed, evaluations included: a step-time ratio only where the two ran as a pair
    walls = {key: float(row["wall_clock_s"]) for key, row in runs.items()}
    for algo in sorted({algo for algo, _, _ in walls} - {"dqn"}):
        ratios = [
            wall / walls["dqn", env_id, seed]
            for (a, env_id, seed), wall in walls.items()
            if a == algo and ("dqn", env_id, seed) in walls
        ]
        if ratios:
            print(
                f"\n{algo} / dqn training wall-clock, same game and seed: median {np.median(ratios):.3f}, "
                f"range {min(ratios):.3f}-{max(ratios):.3f} over {len(ratios)} pairs"
            )


def curves(out: Path, output: Path, window: int) -> None:
    """Learning curves of every finished run of ``out``, one panel per game, saved to ``output``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from stable_baselines3.common.results_plotter import window_func

    runs = finished_runs(out)
    games = sorted({game_of(run["env_id"]) for run in runs})
    algos = sorted({run["algo"] for run in runs})
    columns = min(4, len(games))
    rows = -(-len(games) // columns)
    figure, axes = plt.subplots(rows, columns, figsize=(4 * columns, 3 * rows), squeeze=False)
    colours = {algo: f"C{index}" for index, algo in enumerate(algos)}
    for axis, game in zip(axes.flat, games, strict=False):
        for run in (run for run in runs if game_of(run["env_id"]) == game):
            y, x = training_games(run["run_dir"])
            if len(x) >= window:
                x, y = window_func(x, y, window, np.mean)
            axis.plot(x, y, color=colours[run["algo"]], label=f"{run['algo']} seed {run['seed']}", linewidth=1)
        axis.set_title(game)
        axis.set_xlabel("frames / 4")
        axis.legend(fontsize=7)
    for axis in list(axes.flat)[len(games) :]:
        axis.axis("off")
    axes[0][0].set_ylabel(f"game score (rolling mean of {window})")
    figure.tight_layout()
    figure.savefig(output, dpi=110)
    print(f"{output}: {len(runs)} runs, {len(games)} games")


def training_games(run_dir: str) -> tuple[np.ndarray, np.ndarray]:
    """A run's training-game scores and the frames / 4 at the end of each game (its Monitor's, as in ``curves``)."""
    from stable_baselines3.common.monitor import load_results
    from stable_baselines3.common.results_plotter import X_TIMESTEPS, ts2xy

    frames, scores = ts2xy(load_results(run_dir), X_TIMESTEPS)
    # The Monitor sits under the frame skip: it counts frames, the reset's no-ops and FIRE presses included
    return scores, frames / FRAME_SKIP


def training(out: Path, window: int) -> None:
    """First, last and best rolling ``window`` training games of every finished run of ``out``."""
    print(
        f"| algo | game | seed | training games | first {window} mean | last {window} mean | "
        f"best rolling mean of {window} (frames / 4) |"
    )
    print("|---|---|---|---|---|---|---|")
    for run in finished_runs(out):
        scores, steps = training_games(run["run_dir"])
        if len(scores) < window:
            first = last = best = "-"
        else:
            rolling = np.convolve(scores, np.ones(window) / window, mode="valid")
            peak = int(np.argmax(rolling))
            first, last = f"{scores[:window].mean():.1f}", f"{scores[-window:].mean():.1f}"
            best = f"{rolling[peak]:.1f} ({steps[peak + window - 1]:.0f})"
        print(f"| {run['algo']} | {game_of(run['env_id'])} | {run['seed']} | {len(scores)} | {first} | {last} | {best} |")


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    commands = parser.add_subparsers(dest="command", required=True)
    evaluate_parser = commands.add_parser("evaluate", help="play the final models of a sweep")
    evaluate_parser.add_argument("out", type=Path)
    evaluate_parser.add_argument("--episodes", type=int, default=100)
    evaluate_parser.add_argument(
        "--max-steps", type=int, default=270_000, help="agent steps per run at most (10 games of ALE's longest)"
    )
    evaluate_parser.add_argument("--device", default="auto", help="torch device of the models (auto: cuda if available)")
    evaluate_parser.add_argument("--jobs", type=int, default=1, help="runs played at a time, one process each")
    actions_parser = commands.add_parser("actions", help="the greedy actions of the final models")
    actions_parser.add_argument("out", type=Path)
    actions_parser.add_argument("--games", type=int, default=3)
    actions_parser.add_argument("--max-steps", type=int, default=30_000, help="agent steps per run at most")
    actions_parser.add_argument("--device", default="auto", help="torch device of the models (auto: cuda if available)")
    report_parser = commands.add_parser("report", help="per-game table and aggregates")
    report_parser.add_argument("outs", type=Path, nargs="+")
    report_parser.add_argument("--reps", type=int, default=2000, help="bootstrap resamples")
    curves_parser = commands.add_parser("curves", help="learning curves of the training games")
    curves_parser.add_argument("out", type=Path)
    curves_parser.add_argument("--output", type=Path, required=True, help="image file")
    curves_parser.add_argument("--window", type=int, default=10, help="games per rolling mean")
    training_parser = commands.add_parser("training", help="first, last and best training games of each run")
    training_parser.add_argument("out", type=Path)
    training_parser.add_argument("--window", type=int, default=10, help="games per mean")
    features_parser = commands.add_parser("features", help="greedy actions and feature directions on random play")
    features_parser.add_argument("out", type=Path)
    features_parser.add_argument("--steps", type=int, default=1500, help="random-play states per model")
    features_parser.add_argument("--device", default="auto", help="torch device of the models (auto: cuda if available)")
    args = parser.parse_args(argv)
    if args.command == "evaluate":
        evaluate(args.out, args.episodes, args.max_steps, args.device, args.jobs)
    elif args.command == "actions":
        greedy_actions(args.out, args.games, args.max_steps, args.device)
    elif args.command == "curves":
        curves(args.out, args.output, args.window)
    elif args.command == "features":
        feature_directions(args.out, args.steps, args.device)
    elif args.command == "training":
        training(args.out, args.window)
    else:
        report(args.outs, args.reps)


if __name__ == "__main__":
    main()
