"""
SU beside bsuite's own ``boot_dqn`` baseline on Deep Sea: episodes to solve (bsuite's rule), bsuite's score and the
wall-clock of every run, on the same sizes, agent seeds and action-mapping seeds.

- ``su``: ``SU("MlpPolicy", env)`` with its constructor defaults (``--su-kwargs`` adds arguments), on the package's
  Deep Sea (:class:`sb3_bdqn.envs.DeepSea`, the same action mapping as bsuite's for a mapping seed);
- ``boot_dqn``: ``bsuite.baselines.jax.boot_dqn.default_agent`` (20 members, MLP 50-50 plus a fixed random prior MLP
  scaled by 5, Adam 1e-3, batch 128, an SGD step per env step, target period 4; one member per episode) on bsuite's
  ``DeepSea``, driven by bsuite's ``select_action`` / ``update`` loop;
- ``hyperagent``: HyperAgent's own Deep Sea script and defaults (github.com/szrlee/HyperAgent, commit 014902c) in its
  own venv, through ``benchmarks/hyperagent_deep_sea.py`` (deterministic Deep Sea only).

Each run stops at bsuite's solve episode (the first logged episode whose running bad-episode fraction is under 0.9;
stochastic: 0.8 from episode 100): the score cannot change afterwards. A run is one subprocess with one thread;
``--jobs`` run side by side. Finished runs are appended to ``OUT/runs.jsonl`` and skipped when the command is rerun.

The peer needs jax (a separate venv, CPU wheels from PyPI)::

    python -m venv peers-venv && peers-venv/bin/pip install torch==2.13.0 && peers-venv/bin/pip install -e . \\
        bsuite "pandas<3" jax dm-haiku optax rlax
    peers-venv/bin/python benchmarks/deep_sea_peers.py run OUT --agents su boot_dqn --sizes 10 20 30 --seeds 0 1 2
    peers-venv/bin/python benchmarks/deep_sea_peers.py run OUT --agents su --sizes $(seq 10 2 50) --seeds 0 1 2
    python benchmarks/deep_sea_peers.py report OUT

HyperAgent needs its own venv and source tree (its pinned stack predates Python 3.11; these versions run it)::

    git clone https://github.com/szrlee/HyperAgent && python -m venv ha-venv && ha-venv/bin/pip install torch==2.13.0 \\
        "gym==0.23.1" "numpy<2" tensorboard cloudpickle tqdm numba h5py opencv-python-headless
    HYPERAGENT_PYTHON=ha-venv/bin/python HYPERAGENT_SRC=HyperAgent peers-venv/bin/python benchmarks/deep_sea_peers.py \
        run OUT --agents hyperagent --sizes 10 20 30 40 50 --seeds 0 1 2

``--mapping-seed`` defaults to bsuite's sweep value, 42; ``--mapping-seed agent`` uses each run's agent seed.
"""

import argparse
import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

AGENTS = ["su", "boot_dqn", "hyperagent"]
BSUITE_MAPPING_SEED = 42
ONE_THREAD = {
    "OMP_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "XLA_FLAGS": "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1",
}


def solve_rule(stochastic: bool) -> tuple[float, int]:
    """bsuite's threshold on the running bad fraction and the first episode it looks at."""
    from sb3_bdqn.envs.deep_sea_scoring import bsuite_solve_rule

    rule = bsuite_solve_rule(deterministic=not stochastic)
    return float(rule["threshold"]), int(rule["min_episode"])


def run_su(size: int, seed: int, mapping_seed: int, stochastic: bool, episodes: int, kwargs: dict[str, Any]) -> dict:
    import torch as th

    from sb3_bdqn import SU
    from sb3_bdqn.envs import DeepSea
    from sb3_bdqn.envs.deep_sea_scoring import StopWhenDeepSeaSolved

    th.set_num_threads(1)
    threshold, min_episode = solve_rule(stochastic)
    env = DeepSea(size, deterministic=not stochastic, mapping_seed=mapping_seed)
    env.reset(seed=seed)
    model = SU("MlpPolicy", env, seed=seed, device="cpu", **kwargs)
    stop = StopWhenDeepSeaSolved(thresholds=threshold, logged_only=True, min_episodes=min_episode)
    start = time.perf_counter()
    model.learn(size * episodes, callback=stop)
    seconds = time.perf_counter() - start
    return dict(solved_at=stop.solved_at, episodes=stop.n_episodes, steps=model.num_timesteps, wall_clock_s=seconds)


def run_boot_dqn(size: int, seed: int, mapping_seed: int, stochastic: bool, episodes: int) -> dict:
    from bsuite.baselines.jax import boot_dqn
    from bsuite.environments.deep_sea import DeepSea

    from sb3_bdqn.envs.deep_sea_scoring import is_bsuite_logged

    threshold, min_episode = solve_rule(stochastic)
    env = DeepSea(size, deterministic=not stochastic, seed=seed, mapping_seed=mapping_seed)
    agent = boot_dqn.default_agent(env.observation_spec(), env.action_spec(), seed=seed)
    solved_at, steps, episode = None, 0, 0
    start = time.perf_counter()
    for episode in range(1, episodes + 1):
        timestep = env.reset()
        while not timestep.last():
            action = agent.select_action(timestep)
            new_timestep = env.step(action)
            agent.update(timestep, action, new_timestep)
            timestep = new_timestep
            steps += 1
        bad_fraction = env.bsuite_info()["total_bad_episodes"] / episode
        if episode >= min_episode and is_bsuite_logged(episode) and bad_fraction < threshold:
            solved_at = episode
            break
    seconds = time.perf_counter() - start
    return dict(solved_at=solved_at, episodes=episode, steps=steps, wall_clock_s=seconds)


def run_hyperagent(size: int, seed: int, mapping_seed: int, stochastic: bool, episodes: int) -> dict:
    """HyperAgent's own code in its own venv (``HYPERAGENT_PYTHON``, ``HYPERAGENT_SRC``), via its adapter."""
    from sb3_bdqn.envs.deep_sea_scoring import bsuite_logged_episodes

    if stochastic:
        raise ValueError("the HyperAgent adapter runs the deterministic Deep Sea only")
    threshold, min_episode = solve_rule(stochastic)
    command = [os.environ["HYPERAGENT_PYTHON"], str(Path(__file__).with_name("hyperagent_deep_sea.py"))]
    command += ["--size", str(size), "--seed", str(seed), "--mapping-seed", str(mapping_seed)]
    command += ["--episodes", str(episodes), "--threshold", str(threshold), "--min-episode", str(min_episode)]
    command += ["--logged", ",".join(map(str, bsuite_logged_episodes(episodes)))]
    # TQDM_DISABLE: its trainer draws a progress bar per env step
    result = subprocess.run(command, capture_output=True, text=True, env={**os.environ, "TQDM_DISABLE": "1"}, check=False)
    if result.returncode != 0:
        raise RuntimeError(f"HyperAgent failed: {result.stderr[-2000:]}")
    return json.loads(result.stdout.strip().splitlines()[-1])


def key(row: dict) -> tuple:
    return (row["agent"], row["size"], row["seed"], row["mapping_seed"], row["stochastic"], row.get("su_kwargs", ""))


def one(args: argparse.Namespace) -> None:
    """Run one (agent, size, seed) and print its row as JSON (the ``run`` command's subprocess)."""
    kwargs = eval(args.su_kwargs) if args.su_kwargs else {}
    if args.agent == "su":
        figures = run_su(args.size, args.seed, args.mapping_seed, args.stochastic, args.episodes, kwargs)
    elif args.agent == "boot_dqn":
        figures = run_boot_dqn(args.size, args.seed, args.mapping_seed, args.stochastic, args.episodes)
    else:
        figures = run_hyperagent(args.size, args.seed, args.mapping_seed, args.stochastic, args.episodes)
    print(json.dumps(dict(figures, steps_per_s=figures["steps"] / figures["wall_clock_s"])))


def run(args: argparse.Namespace) -> None:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results = out / "runs.jsonl"
    done = {key(json.loads(line)) for line in results.read_text().splitlines()} if results.exists() else set()
    jobs = []
    for size in args.sizes:
        for seed in args.seeds:
            for agent in args.agents:
                mapping_seed = seed if args.mapping_seed == "agent" else int(args.mapping_seed)
                row = dict(
                    agent=agent,
                    size=size,
                    seed=seed,
                    mapping_seed=mapping_seed,
                    stochastic=args.stochastic,
                    su_kwargs=args.su_kwargs if agent == "su" else "",
                    episode_budget=args.episodes,
                )
                if key(row) not in done:
                    jobs.append(row)
    print(f"{len(jobs)} runs to go ({len(done)} finished before)", flush=True)

    def launch(row: dict) -> None:
        command = [sys.executable, __file__, "_one", row["agent"], str(row["size"]), str(row["seed"])]
        command += ["--mapping-seed", str(row["mapping_seed"]), "--episodes", str(args.episodes)]
        command += ["--stochastic"] * row["stochastic"] + (["--su-kwargs", row["su_kwargs"]] if row["su_kwargs"] else [])
        result = subprocess.run(command, capture_output=True, text=True, env={**os.environ, **ONE_THREAD}, check=False)
        if result.returncode != 0:
            print(f"FAILED {row}: {result.stderr[-2000:]}", flush=True)
            return
        row = {**row, **json.loads(result.stdout.strip().splitlines()[-1])}
        with results.open("a") as file:
            file.write(json.dumps(row) + "\n")
        print(
            f"{row['agent']:8s} N={row['size']:3d} seed={row['seed']} solved_at={row['solved_at']} "
            f"({row['wall_clock_s']:.0f} s, {row['steps_per_s']:.0f} steps/s)",
            flush=True,
        )

    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        list(pool.map(launch, jobs))


def report(args: argparse.Namespace) -> None:
    from sb3_bdqn.envs.deep_sea_scoring import deep_sea_score

    rows = [json.loads(line) for path in args.out for line in (Path(path) / "runs.jsonl").read_text().splitlines()]
    for stochastic in sorted({row["stochastic"] for row in rows}):
        variant = [row for row in rows if row["stochastic"] == stochastic]
        print(f"\n## deep_sea{'_stochastic' if stochastic else ''}\n")
        configs = sorted({(row["agent"], row.get("su_kwargs", "")) for row in variant})
        names = [agent + (f" {kwargs}" if kwargs else "") for agent, kwargs in configs]
        print("| N | " + " | ".join(f"{name}: solved at (median; per seed)" for name in names) + " | wall-clock s (median) |")
        print("|---|" + "---|" * (len(names) + 1))
        for size in sorted({row["size"] for row in variant}):
            cells, clocks = [], []
            for agent, kwargs in configs:
                runs = sorted(
                    (
                        row
                        for row in variant
                        if (row["agent"], row.get("su_kwargs", "")) == (agent, kwargs) and row["size"] == size
                    ),
                    key=lambda row: row["seed"],
                )
                if not runs:
                    cells.append("-")
                    clocks.append("-")
                    continue
                # An unsolved run counts as later than any budget
                solved = [row["solved_at"] if row["solved_at"] is not None else np.inf for row in runs]
                median = np.median(solved)
                per_seed = ", ".join(
                    f"not in {row['episodes']}" if row["solved_at"] is None else str(row["solved_at"]) for row in runs
                )
                cells.append(f"{'not solved' if np.isinf(median) else f'{median:.0f}'} ({per_seed})")
                clocks.append(f"{np.median([row['wall_clock_s'] for row in runs]):.0f}")
            print(f"| {size} | " + " | ".join(cells) + " | " + " / ".join(clocks) + " |")
        print("\nbsuite score (fraction of the sizes run solved in < 2^N + 100 episodes), per seed:")
        for agent, kwargs in configs:
            scores = []
            for seed in sorted({row["seed"] for row in variant}):
                by_size = {
                    row["size"]: row["solved_at"]
                    for row in variant
                    if (row["agent"], row.get("su_kwargs", "")) == (agent, kwargs) and row["seed"] == seed
                }
                if by_size:
                    scores.append(f"seed {seed}: {deep_sea_score(by_size):.2f} over {len(by_size)} sizes")
            print(f"- {agent}{' ' + kwargs if kwargs else ''}: " + "; ".join(scores))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    commands = parser.add_subparsers(dest="command", required=True)
    run_parser = commands.add_parser("run", help="run the missing (agent, size, seed) combinations")
    run_parser.add_argument("out")
    run_parser.add_argument("--agents", nargs="+", choices=AGENTS, default=["su", "boot_dqn"])
    run_parser.add_argument("--sizes", nargs="+", type=int, default=[10, 20, 30, 40, 50])
    run_parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    run_parser.add_argument("--mapping-seed", default=str(BSUITE_MAPPING_SEED), help="an integer, or 'agent'")
    run_parser.add_argument("--stochastic", action="store_true", help="deep_sea_stochastic")
    run_parser.add_argument("--episodes", type=int, default=10_000, help="budget per run (bsuite: 10,000)")
    run_parser.add_argument("--su-kwargs", default="", help="extra SU arguments, a Python dict literal")
    run_parser.add_argument("--jobs", type=int, default=2)
    one_parser = commands.add_parser("_one")
    one_parser.add_argument("agent", choices=AGENTS)
    one_parser.add_argument("size", type=int)
    one_parser.add_argument("seed", type=int)
    one_parser.add_argument("--mapping-seed", type=int, required=True)
    one_parser.add_argument("--stochastic", action="store_true")
    one_parser.add_argument("--episodes", type=int, required=True)
    one_parser.add_argument("--su-kwargs", default="")
    report_parser = commands.add_parser("report", help="tables of finished runs")
    report_parser.add_argument("out", nargs="+")
    args = parser.parse_args()
    {"run": run, "_one": one, "report": report}[args.command](args)


if __name__ == "__main__":
    main()
