"""Versions of the packages a run depends on, recorded in every run's config.json."""

from __future__ import annotations

import importlib
import platform

#: The packages every run records; a trainer adds its own (stable_baselines3, ray).
CORE_PACKAGES = ("torch", "pettingzoo", "gymnasium", "pymunk", "numpy")


def package_versions(*trainers: str) -> dict[str, str]:
    """``{"barswarm": ..., <trainer>: ..., "torch": ..., ..., "python": ...}``."""
    import barswarm_env

    out = {"barswarm": barswarm_env.__version__}
    for name in (*trainers, *CORE_PACKAGES):
        module = importlib.import_module(name)
        out[name] = getattr(module, "__version__", None) or getattr(module, "version", "unknown")
    out["python"] = platform.python_version()
    return out
