"""
Summarise the runs of benchmarks/atari_gpu.sh: agent steps/s, gradient steps/s and the episode returns so far.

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
    print(
        "| algo | agent steps | frames | wall-clock (s) | agent steps/s | gradient steps/s | episodes | "
        "last 10 returns (mean) |"
    )
    print("|---|---|---|---|---|---|---|---|")
    curves = {}
    for log in sorted(args.results.glob("*.log")):
        algo = log.stem
        monitor_dirs = sorted((args.results / "logs" / algo).glob("*_*"))
        episodes = load_results(str(monitor_dirs[-1])) if monitor_dirs else None
        if episodes is None or len(episodes) == 0:
            print(f"| {algo} | no finished episode: see {log} | | | | | | |")
            continue
        text = log.read_text()
        # SB3's logger counts agent steps; the Monitor sits under AtariWrapper and counts emulator frames
        steps, fps = last_logged(text, "total_timesteps"), last_logged(text, "fps")
        elapsed, updates = last_logged(text, "time_elapsed"), last_logged(text, "n_updates")
        # gradient steps/s over the logged window in which training ran
        if len(updates) >= 2:
            update_rate = (updates[-1] - updates[0]) / (elapsed[-1] - elapsed[-len(updates)])
        else:
            update_rate = float("nan")
        returns = episodes["r"].to_numpy()
        print(
            f"| {algo} | {int(steps[-1]) if steps else 'n/a'} | {int(episodes['l'].sum())} | {episodes['t'].iloc[-1]:.0f} | "
            f"{fps[-1] if fps else float('nan'):.0f} | {update_rate:.0f} | {len(returns)} | {np.mean(returns[-10:]):.1f} |"
        )
        curves[algo] = (np.cumsum(episodes["l"].to_numpy()), returns)
    print("\nEpisode returns so far (emulator frames: return)")
    for algo, (cumulative_steps, returns) in curves.items():
        print(f"- {algo}: " + ", ".join(f"{s}: {r:.0f}" for s, r in zip(cumulative_steps, returns, strict=True)))


if __name__ == "__main__":
    main()
