"""
Print the tuning table of this folder (markdown): per game and seed, BDQN with ``noise_variance=1`` (``fixed/``)
against ``"auto"`` (``auto/``): final evaluation, mean of the evaluations, training return over the last 10% of
episodes and the noise variance of the saved model. Run from the repository root after ``run.sh``. The saved models
are not kept in git: their noise variances are copied to ``noise_variances.json`` (per run folder) whenever a model is
there, and read from it otherwise.
"""

import json
from pathlib import Path

import numpy as np
import pandas as pd

from sb3_bdqn import BDQN

FOLDER = Path(__file__).parent
VARIANCES = FOLDER / "noise_variances.json"


def main() -> None:
    variances = json.loads(VARIANCES.read_text()) if VARIANCES.exists() else {}
    rows = []
    for config, label in (("fixed", "1"), ("auto", '`"auto"`')):
        results = pd.read_csv(FOLDER / config / "results.csv")
        for _, run in results[results.status.str.startswith("done")].iterrows():
            run_dir = FOLDER / config / "logs" / "bdqn" / Path(run.run_dir).name
            evaluations = np.load(run_dir / "evaluations.npz")["results"]
            model_path = run_dir / f"{run.env.replace('/', '-')}.zip"
            key = str(run_dir.relative_to(FOLDER))
            if model_path.exists():
                variances[key] = BDQN.load(model_path, device="cpu").noise_variance_estimate
            game = run.env.split("/")[-1].removesuffix("-v1")
            rows.append((game, run.seed, config == "auto", label, run.final_eval_mean, evaluations.mean(),
                         run.train_return_last10pct, variances[key]))  # fmt: skip
    VARIANCES.write_text(json.dumps(variances, indent=1, sort_keys=True) + "\n")
    print("| game | seed | `noise_variance` | final evaluation | mean of the evaluations | training return | sigma^2 |")
    print("|---|---|---|---|---|---|---|")
    for game, seed, _, label, final, mean, train, variance in sorted(rows):
        print(f"| {game} | {seed} | {label} | {final:.1f} | {mean:.2f} | {train:.2f} | {variance:.2g} |")


if __name__ == "__main__":
    main()
