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


#: Band drawn around 2h in Fig. 1c: the paper's +-0.01 m of 0.665 m.
SPACING_BAND = 0.015


def plot_episode(record, bound: float, title: str, path: Path, two_h=None) -> Path:
    """Fig. 1 of the paper for one episode; with robots (unicycle), panel (c) is their spacing."""
    plt = _pyplot()
    s = record.series
    t = s["time"]
    robots = record.robot_spacing is not None
    fig, axes = plt.subplots(1, 4 if robots else 3, figsize=(20 if robots else 15, 4.2))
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
    if robots:
        ax = axes[2]
        for k in range(record.robot_spacing.shape[1]):
            ax.plot(t, record.robot_spacing[:, k], lw=1)
        ref = float(np.mean(two_h))
        ax.axhline(ref, color="k", ls="--", label=f"2h = {ref:.3f} m")
        ax.axhspan(ref * (1 - SPACING_BAND), ref * (1 + SPACING_BAND), color="0.85", label="+-1.5 %")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("robot-to-robot distance (m)")
        ax.set_title("(c) robot-to-robot distance of every bar")
        ax.legend(loc="upper right")
    ax = axes[-1]
    ax.plot(t, s["polar_order"], label="polar |<e^{j theta}>|")
    ax.plot(t, s["nematic_order"], label="nematic |<e^{2j theta}>|")
    ax.set_ylim(0, 1.05)
    ax.set_xlabel("time (s)")
    ax.set_title(f"({'d' if robots else 'c'}) orientation order")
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
