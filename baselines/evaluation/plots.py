"""Matplotlib figures of the evaluation core.

* ``plot_episode``: one episode in the form of the paper's Fig. 1: (a) J and its
  rate over time, (b) segment distance of every bar to bar_0 with Theorem 2's
  bound, (c) order parameters (with robots, also their spacing);
* ``plot_over_time``: J / J(0), diameter, minimum distance, cumulative collisions
  and polar order over an episode, mean over the episodes, a line per policy;
* ``plot_against_n``: one metric of a size sweep against N, a line per policy,
  the mean with its 95 % interval (``aggregate.mean_ci``) as error bars;
* ``plot_history``: evaluation metrics against training timesteps, a line per run.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def pyplot():
    """matplotlib.pyplot on the Agg backend (files only, no window)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


#: Band drawn around 2h in Fig. 1c: the paper's +-0.01 m of 0.665 m.
SPACING_BAND = 0.015


def plot_episode(record, bound: float, title: str, path: Path, two_h=None) -> Path:
    """Fig. 1 of the paper for one episode; with robots (unicycle), panel (c) is their spacing."""
    plt = pyplot()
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


def plot_over_time(records_by_policy: dict, path: Path) -> Path:
    """Mean over episodes of five series, a line per policy (``{policy: [EpisodeRecord, ...]}``)."""
    plt = pyplot()
    panels = (
        ("J / J(0)", lambda r: r.series["lyapunov"] / r.series["lyapunov"][0], "log"),
        ("diameter (m)", lambda r: r.series["diameter"], "linear"),
        ("min distance (m)", lambda r: r.series["min_distance"], "linear"),
        ("collision events (cumulative)", lambda r: r.series["collisions"], "linear"),
        ("polar order", lambda r: r.series["polar_order"], "linear"),
    )
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.8))
    for ax, (label, fn, scale) in zip(axes, panels):
        for name, records in records_by_policy.items():
            t = records[0].series["time"]
            with np.errstate(divide="ignore", invalid="ignore"):  # J(0) = 0: not drawn
                ax.plot(t, np.mean([fn(r) for r in records], axis=0), label=name)
        ax.set_yscale(scale)
        ax.set_xlabel("time (s)")
        ax.set_title(label)
    axes[0].legend(fontsize=8)
    fig.suptitle("mean over episodes")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


#: Metrics plotted on a symmetric log axis (counts spanning 0 to thousands).
COUNTS = ("collisions", "steps_in_contact")


def plot_against_n(stats: dict, metric: str, path: Path) -> Path:
    """``metric`` against N per policy, from ``aggregate(rows, ("n_bars", "policy"))``: mean and 95 % interval."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 4))
    for name in dict.fromkeys(p for _, p in stats):
        sizes = sorted(n for n, p in stats if p == name)
        s = [stats[(n, name)][metric] for n in sizes]
        mean = np.array([x["mean"] for x in s])
        low = np.array([x["ci_low"] for x in s])
        high = np.array([x["ci_high"] for x in s])
        drawn = np.isfinite(mean)
        bars = np.isfinite(low) & np.isfinite(high)  # one episode, or none finite: the point alone
        low, high = np.where(bars, mean - low, 0.0), np.where(bars, high - mean, 0.0)
        ax.errorbar(
            np.array(sizes)[drawn], mean[drawn], yerr=(low[drawn], high[drawn]), marker="o", capsize=3, label=name
        )
    all_sizes = sorted({n for n, _ in stats})
    ax.set_xscale("log")
    ax.set_xticks(all_sizes, [str(n) for n in all_sizes])
    ax.minorticks_off()
    if metric in COUNTS:
        ax.set_yscale("symlog", linthresh=1.0)  # 0 stays visible next to thousands
        ax.set_ylim(bottom=0.0)
    ax.set_xlabel("number of bars N")
    ax.set_ylabel(f"{metric} (mean, 95 % interval)")
    ax.set_title(metric)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


#: Panels of ``plot_history``: (column of eval_history.csv, title).
HISTORY_PANELS = (
    ("j_reduction", "J reduction"),
    ("collisions", "collision events / episode"),
    ("final_diameter", "final diameter (m)"),
    ("final_polar_order", "final polar order"),
)


def plot_history(histories: dict, path: Path, title: str) -> Path:
    """``{run name: {column: array}}`` (``eval_history.csv`` columns) against ``timesteps``, a panel per metric."""
    plt = pyplot()
    fig, axes = plt.subplots(1, len(HISTORY_PANELS), figsize=(4.2 * len(HISTORY_PANELS), 3.8))
    for ax, (key, label) in zip(axes, HISTORY_PANELS):
        for name, h in histories.items():
            order = np.argsort(h["timesteps"], kind="stable")
            ax.plot(h["timesteps"][order], h[key][order], marker=".", label=name)
        ax.set_xlabel("training timesteps")
        ax.set_title(label)
    axes[0].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
