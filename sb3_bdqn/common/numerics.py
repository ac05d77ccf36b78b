"""
Floating-point mode for gradient steps on CPU.

BDQN's head weights are small (prior variance 1e-3), so the gradients reaching its torso are ~30x smaller than
DQN's, and the optimizer's running moments of parameters whose gradient is (often) zero decay geometrically
through the float32 denormal range (below 1.2e-38). x86 CPUs handle denormal operands in microcode, tens of times
slower: on MinAtar Breakout, BDQN without the flushing ran at 1.24x DQN's step time, with it at 1.04x
(benchmarks/overhead.py prints both and the denormal share of each model's optimizer moments). Flushing denormals
to zero changes values only below 1.2e-38.
"""

from collections.abc import Iterator
from contextlib import contextmanager

import torch as th

_SMALLEST_NORMAL = th.finfo(th.float32).tiny


def flush_denormal_enabled() -> bool:
    """Whether the calling thread flushes float32 denormals to zero (torch has no getter: probe it)."""
    return float(th.full((1,), _SMALLEST_NORMAL) * 0.5) == 0.0


@contextmanager
def flushed_denormals(device: th.device) -> Iterator[None]:
    """
    Run the block with denormals flushed to zero (``torch.set_flush_denormal``) when ``device`` is the CPU, then
    restore the mode the caller had. Other devices are left alone (their kernels do not run on the host).

    :param device: Device the computation runs on
    """
    if device.type != "cpu" or flush_denormal_enabled():
        yield
        return
    supported = th.set_flush_denormal(True)
    try:
        yield
    finally:
        if supported:
            th.set_flush_denormal(False)
