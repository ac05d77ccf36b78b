"""
Probe: benchmarks/su_noise_diagnostics.py with SU's reward-feature head ending in the identity instead of a ReLU (its
features can then not die at zero). Run from the repository root with the diagnostics script's arguments, e.g.

    python benchmarks/results/su_noise_tuning/diagnostics/linear_phi_probe.py --variant reward_noise --size 16 \
        --seed 102 --mapping-seed 42 --episodes 800 --window 100 "policy_draws='joint'" policy_noise_scale=1.0
"""

import runpy
import sys
from typing import Any

import torch.nn as nn

from sb3_bdqn.su import policies

original_init = policies.SUNetwork.__init__


def init(self: policies.SUNetwork, *args: Any, **kwargs: Any) -> None:
    original_init(self, *args, **kwargs)
    assert isinstance(self.phi_net[-1], nn.ReLU)
    self.phi_net[-1] = nn.Identity()


policies.SUNetwork.__init__ = init  # type: ignore[method-assign]
sys.argv = ["su_noise_diagnostics.py", *sys.argv[1:]]
runpy.run_path("benchmarks/su_noise_diagnostics.py", run_name="__main__")
