"""
Summarise the runs of benchmarks/atari_gpu.sh: env steps/s, gradient steps/s and the episode returns so far.

    python benchmarks/atari_report.py runs/atari_gpu
"""

import argparse
import re
from pathlib import Path

import numpy as np
from stable_baselines3.common.monitor import load_results


def last_logged(log_text: str, key: str) -> list[float]:
    """Values of ``key`` in the tables that SB3's logger printed (verbose=1)."""
    return [float(value) for value in re.findall(rf"\|\s+{re.escape(key)}\s+\|\s+([-\d.e+]+)\s+\|", log_text)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("results", type=Path)
    args = parser.parse_args()
    print("| algo | env steps | wall-clock (s) | env steps/s | gradient steps/s | episodes | last 10 returns (mean) |")
    print("|---|---|---|---|---|---|---|")
    curves = {}
    for log in sorted(args.results.glob("*.log")):
        algo = log.stem
        monitor_dirs = sorted((args.results / "logs" / algo).glob("*_*"))
        if not monitor_dirs:
            print(f"| {algo} | no run directory: see {log} |")
            continue
        episodes = load_results(str(monitor_dirs[-1]))
        text = log.read_text()
        elapsed, updates = last_logged(text, "time_elapsed"), last_logged(text, "n_updates")
        steps = int(episodes["l"].sum())
        wall = float(episodes["t"].iloc[-1]) if len(episodes) else float("nan")
        # gradient steps/s over the logged window in which training ran
        if len(updates) >= 2:
            update_rate = (updates[-1] - updates[0]) / (elapsed[-1] - elapsed[-len(updates)])
        else:
            update_rate = float("nan")
        returns = episodes["r"].to_numpy()
        print(
            f"| {algo} | {steps} | {wall:.0f} | {steps / wall:.0f} | {update_rate:.0f} | {len(returns)} | "
            f"{np.mean(returns[-10:]) if len(returns) else float('nan'):.1f} |"
        )
        curves[algo] = (np.cumsum(episodes["l"].to_numpy()), returns)
    print("\nEpisode returns so far (env steps: return)")
    for algo, (cumulative_steps, returns) in curves.items():
        print(f"- {algo}: " + ", ".join(f"{s}: {r:.0f}" for s, r in zip(cumulative_steps, returns, strict=True)))


if __name__ == "__main__":
    main()
