"""Matplotlib figures in the form of the paper's Fig. 1, and a policy comparison.

Fig. 1 form, for one episode: (a) J and its rate over time, (b) segment
distance of every bar to bar_0 with Theorem 2's bound, (c) order parameters.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_episode(record, bound: float, title: str, path: Path) -> Path:
    plt = _pyplot()
    s = record.series
    t = s["time"]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    ax = axes[0]
    ax.plot(t, s["lyapunov"], label="J(s)")
    ax.set_yscale("log")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("J")
    rate_ax = ax.twinx()
    rate_ax.plot(t, s["lyapunov_rate"], color="tab:red", alpha=0.7, label="dJ/dt")
    rate_ax.set_ylabel("dJ/dt", color="tab:red")
    ax.set_title("(a) Lyapunov function and its rate")
    ax = axes[1]
    for k in range(1, record.distance_to_first.shape[1]):
        ax.plot(t, record.distance_to_first[:, k], lw=1)
    ax.axhline(bound, color="k", ls="--", label=f"Theorem 2 bound {bound:.2f} m")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("segment distance to bar_0 (m)")
    ax.set_title("(b) distances to bar_0")
    ax.legend(loc="upper right")
    ax = axes[2]
    ax.plot(t, s["polar_order"], label="polar |<e^{j theta}>|")
    ax.plot(t, s["nematic_order"], label="nematic |<e^{2j theta}>|")
    ax.set_ylim(0, 1.05)
    ax.set_xlabel("time (s)")
    ax.set_title("(c) orientation order")
    ax.legend(loc="lower right")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_comparison(records_by_policy: dict, path: Path) -> Path:
    """Mean J / J(0) and diameter over time, one line per policy."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for name, records in records_by_policy.items():
        t = records[0].series["time"]
        rel = np.mean([r.series["lyapunov"] / r.series["lyapunov"][0] for r in records], axis=0)
        diam = np.mean([r.series["diameter"] for r in records], axis=0)
        axes[0].plot(t, rel, label=name)
        axes[1].plot(t, diam, label=name)
    axes[0].set_yscale("log")
    axes[0].set_ylabel("J / J(0) (mean over episodes)")
    axes[1].set_ylabel("diameter (m, mean over episodes)")
    for ax in axes:
        ax.set_xlabel("time (s)")
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
