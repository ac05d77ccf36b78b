"""
Probe: benchmarks/su_noise_diagnostics.py with the reward noise of the stochastic variant at one bottom corner only,
``CORNER=left`` (column 0, where most episodes end) or ``CORNER=right`` (the treasure's column). Run from the
repository root with the diagnostics script's arguments, e.g.

    CORNER=left python benchmarks/results/su_noise_tuning/diagnostics/corner_noise_probe.py --variant stochastic \
        --size 8 --seed 101 --mapping-seed 42 --episodes 400 --window 100
"""

import os
import runpy
import sys
from typing import Any

from sb3_bdqn.envs.deep_sea import DeepSea

noisy_column = {"left": 0, "right": -1}[os.environ["CORNER"]]
original_step = DeepSea.step


def step(self: DeepSea, action: Any) -> Any:
    # The environment adds N(0, 1) in the last row at both end columns; keep it at one of them
    self.reward_noise = self._row == self.size - 1 and self._column == noisy_column % self.size
    return original_step(self, action)


DeepSea.step = step  # type: ignore[method-assign]
sys.argv = ["su_noise_diagnostics.py", *sys.argv[1:]]
runpy.run_path("benchmarks/su_noise_diagnostics.py", run_name="__main__")
