"""
Module paths of sb3-bdqn 0.1.0, whose flat layout had one module per concept at the top level.

SB3 pickles classes by module path (``policy_class``, ``replay_buffer_class``, ``policy_kwargs``' features extractor),
and rl-zoo3 logs name wrappers and buffers by path in ``config.yml``: models and logs saved by 0.1.0 name the paths
below, which resolve here to the modules that now hold those classes.
"""

import importlib
import sys
import types

#: old module path -> the modules whose public names it exposes
LEGACY_MODULES: dict[str, tuple[str, ...]] = {
    "sb3_bdqn.policies": ("sb3_bdqn.bdqn.policies",),
    "sb3_bdqn.su_policies": ("sb3_bdqn.su.policies",),
    "sb3_bdqn.buffers": ("sb3_bdqn.common.buffers",),
    "sb3_bdqn.zoo_utils": ("sb3_bdqn.common.wrappers", "sb3_bdqn.common.torch_layers"),
}


def alias_legacy_modules() -> None:
    """Make every path of :data:`LEGACY_MODULES` importable (idempotent)."""
    for old_name, new_names in LEGACY_MODULES.items():
        if old_name in sys.modules:
            continue
        modules = [importlib.import_module(name) for name in new_names]
        if len(modules) == 1:
            sys.modules[old_name] = modules[0]
            continue
        combined = types.ModuleType(old_name, f"sb3-bdqn 0.1.0 path of {', '.join(new_names)}")
        for module in modules:
            combined.__dict__.update({key: value for key, value in vars(module).items() if not key.startswith("_")})
        sys.modules[old_name] = combined
