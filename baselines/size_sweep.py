"""Size sweep: the baselines at several swarm sizes (``barswarm-eval --sizes 3,10,30,100``).

Each size N runs on ``barswarm_env.sizing.sized_kwargs(N)`` (the paper's density,
episode length and aggregation threshold scaled with N, every graph neighbour
observed, the clearance barrier), then the caller's ``--topology``,
``--consensus`` and ``--env KEY=VALUE`` overrides. Every policy runs on the same
seeds at every size. Besides the per-episode summary of ``baselines.rollout``,
each episode reports ``clusters``: the connected components of the final
proximity graph (pairs within ``interaction_radius``), 1 for a single aggregate.

``python -m baselines.size_sweep --merge DIR ... --out DIR`` joins the rows of
several sweeps (e.g. seeds run in chunks) into one set of outputs.

With ``--out DIR`` it writes ``sweep.json``, ``sweep.csv`` (one row per size,
policy and seed), ``sweep.md`` (one table: size x policy, mean and range of every
metric) and ``sweep_<metric>.png``, one plot per metric against N.
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np

from barswarm_env import barswarm_v0
from barswarm_env.sizing import sized_kwargs

from .policies import DEFAULT_POLICIES, POLICIES, make_policy
from .rollout import run_episode, summary_keys

#: Policies of the sweep when ``--policies`` is left at the evaluation's default.
SWEEP_POLICIES = ("expert", "expert_bare", "point_mass")
#: Extra per-episode metric of the sweep.
CLUSTERS = "clusters"
#: Metrics plotted on a symmetric log axis (counts spanning 0 to thousands).
COUNTS = ("collisions", "steps_in_contact")


def components(n: int, edges: np.ndarray) -> int:
    """Number of connected components of the graph on ``n`` nodes with ``edges`` (E, 2)."""
    labels = np.arange(n)
    edges = np.asarray(edges, dtype=int).reshape(-1, 2)
    while True:
        low = np.minimum(labels[edges[:, 0]], labels[edges[:, 1]])
        new = labels.copy()
        np.minimum.at(new, edges[:, 0], low)
        np.minimum.at(new, edges[:, 1], low)
        new = new[new]  # pointer jumping: follow labels to their own label
        if np.array_equal(new, labels):
            return int(len(np.unique(labels)))
        labels = new


def final_clusters(env) -> int:
    """Connected components of the proximity graph (d_ij <= interaction_radius) of the env's current state."""
    base = env.unwrapped
    d = base.distance_matrix
    i, j = np.triu_indices(base.config.n_bars, 1)
    close = d[i, j] <= base.config.interaction_radius
    return components(base.config.n_bars, np.stack((i[close], j[close]), axis=1))


def size_kwargs(n: int, overrides: dict) -> dict:
    """Env keywords of size ``n``: the sizing rule, then ``overrides``."""
    return {**sized_kwargs(n), **overrides}


def sweep(sizes, policies, seeds, overrides: dict, progress: bool = True) -> list[dict]:
    """One row per (size, policy, seed): ``{"n_bars", "policy", "seed", **summary, "clusters"}``."""
    from tqdm.auto import tqdm

    bar = tqdm(total=len(sizes) * len(policies) * len(seeds), desc="episodes", disable=not progress, file=sys.stderr)
    rows = []
    for n in sizes:
        env = barswarm_v0.parallel_env(**size_kwargs(n, overrides))
        for name in policies:
            for seed in seeds:
                bar.set_postfix(n_bars=n, policy=name)
                record = run_episode(env, make_policy(name, env, seed), seed)
                rows.append(
                    {"n_bars": n, "policy": name, "seed": seed, **record.summary, CLUSTERS: final_clusters(env)}
                )
                bar.update()
        env.close()
    bar.close()
    return rows


def metric_keys(rows) -> tuple[str, ...]:
    """Summary metrics present in every row, in table order, then ``clusters``."""
    keys = [k for k in summary_keys([]) if all(k in r for r in rows)]
    keys += [
        k for k in rows[0] if k not in keys and k not in ("n_bars", "policy", "seed") and all(k in r for r in rows)
    ]
    return tuple(keys)


def _groups(rows):
    groups: dict[tuple[int, str], list[dict]] = {}
    for r in rows:
        groups.setdefault((r["n_bars"], r["policy"]), []).append(r)
    return groups


def aggregate(rows) -> dict:
    """{(n_bars, policy): {metric: {"mean", "min", "max"}}} over seeds (mean inf if any episode is)."""
    out = {}
    for key, group in _groups(rows).items():
        out[key] = {}
        for m in metric_keys(rows):
            v = np.array([r[m] for r in group], dtype=float)
            out[key][m] = {"mean": float(v.mean()), "min": float(v.min()), "max": float(v.max())}
    return out


def format_table(rows) -> str:
    """Markdown table: one row per (size, policy), mean [min, max] of every metric over the seeds."""
    keys = metric_keys(rows)
    lines = ["| N | policy | episodes | " + " | ".join(keys) + " |", "|" + "---|" * (len(keys) + 3)]
    for (n, name), stats in aggregate(rows).items():
        count = len(_groups(rows)[(n, name)])
        cells = [f"{stats[k]['mean']:.3g} [{stats[k]['min']:.3g}, {stats[k]['max']:.3g}]" for k in keys]
        lines.append(f"| {n} | {name} | {count} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot_metric(rows, metric: str, path: Path) -> Path:
    """Mean of ``metric`` against N per policy, with the seeds' range as error bars."""
    from .plots import _pyplot

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 4))
    stats = aggregate(rows)
    for name in dict.fromkeys(r["policy"] for r in rows):
        sizes = sorted({n for n, p in stats if p == name})
        mean = np.array([stats[(n, name)][metric]["mean"] for n in sizes])
        with np.errstate(invalid="ignore"):  # inf - inf (never aggregated): not drawn
            low = mean - np.array([stats[(n, name)][metric]["min"] for n in sizes])
            high = np.array([stats[(n, name)][metric]["max"] for n in sizes]) - mean
        finite = np.isfinite(mean) & np.isfinite(low) & np.isfinite(high)
        ax.errorbar(
            np.array(sizes)[finite], mean[finite], yerr=(low[finite], high[finite]), marker="o", capsize=3, label=name
        )
    ax.set_xscale("log")
    all_sizes = sorted({n for n, _ in stats})
    ax.set_xticks(all_sizes, [str(n) for n in all_sizes])
    ax.minorticks_off()
    if metric in COUNTS:
        ax.set_yscale("symlog", linthresh=1.0)  # 0 stays visible next to thousands
        ax.set_ylim(bottom=0.0)
    ax.set_xlabel("number of bars N")
    ax.set_ylabel(f"{metric} (mean, range over seeds)")
    ax.set_title(metric)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def write_outputs(rows, out: Path, meta: dict) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    keys = metric_keys(rows)
    written = [out / "sweep.json", out / "sweep.csv", out / "sweep.md"]
    stats = {f"{n}/{p}": v for (n, p), v in aggregate(rows).items()}
    written[0].write_text(json.dumps({**meta, "episodes": rows, "aggregate": stats}, indent=2))
    with written[1].open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["n_bars", "policy", "seed", *keys])
        for r in rows:
            w.writerow([r["n_bars"], r["policy"], r["seed"], *(r[k] for k in keys)])
    written[2].write_text(format_table(rows) + "\n")
    written += [plot_metric(rows, k, out / f"sweep_{k}.png") for k in keys]
    return written


def parse_sizes(text: str) -> list[int]:
    """``"3,10,30"`` -> [3, 10, 30]; a clear ValueError otherwise."""
    try:
        sizes = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        sizes = []
    if not sizes or any(n < 2 for n in sizes):
        raise ValueError(f"--sizes {text!r} is invalid: expected comma-separated ints >= 2, e.g. --sizes 3,10,30,100")
    return sizes


def run_from_args(args) -> int:
    """``barswarm-eval --sizes ...`` (``baselines.evaluate`` arguments): validate, sweep, print, write; exit status."""
    from .evaluate import env_kwargs

    try:
        overrides = env_kwargs(args)
        sizes = parse_sizes(args.sizes)
        if args.n_bars is not None:
            raise ValueError("--n-bars and --sizes are exclusive: --sizes sets the number of bars")
        text = args.policies if args.policies != ",".join(DEFAULT_POLICIES) else ",".join(SWEEP_POLICIES)
        policies = [p.strip() for p in text.split(",") if p.strip()]
        for name in policies:
            if name not in POLICIES:
                raise ValueError(f"unknown policy {name!r}: choose from {', '.join(POLICIES)}")
        if args.episodes < 1:
            raise ValueError(f"--episodes={args.episodes} is invalid: must be >= 1")
        overrides = {k: v for k, v in overrides.items() if k not in ("scenario", "n_bars")}
        for n in sizes:  # build every env and policy once, so a bad override fails here, in one line
            probe = barswarm_v0.parallel_env(**size_kwargs(n, overrides))
            for name in policies:
                make_policy(name, probe, args.seed)
    except (ValueError, TypeError) as exc:
        print(f"barswarm-eval: error: {exc}", file=sys.stderr)
        return 2
    seeds = list(range(args.seed, args.seed + args.episodes))
    rows = sweep(sizes, policies, seeds, overrides, not args.no_progress)
    print(f"sizes {sizes}, policies {policies}, seeds {seeds[0]}..{seeds[-1]}, overrides {overrides}")
    print(format_table(rows))
    if args.out:
        meta = {"sizes": sizes, "policies": policies, "seeds": seeds, "overrides": overrides}
        meta["env"] = {n: barswarm_v0.parallel_env(**size_kwargs(n, overrides)).config.to_dict() for n in sizes}
        print("wrote " + ", ".join(str(p) for p in write_outputs(rows, args.out, meta)))
    return 0


def merge(dirs, out: Path) -> list[Path]:
    """Join the ``sweep.json`` rows of several sweep directories and write one set of outputs to ``out``."""
    rows, meta = [], {"merged": [str(d) for d in dirs]}
    for d in dirs:
        data = json.loads((Path(d) / "sweep.json").read_text())
        if data.get("overrides") != meta.setdefault("overrides", data.get("overrides")):
            raise ValueError(f"{d} has overrides {data.get('overrides')}, not {meta['overrides']}: merge only like")
        rows += data["episodes"]
        meta.setdefault("env", {}).update(data.get("env", {}))
    rows.sort(key=lambda r: (r["n_bars"], r["policy"], r["seed"]))
    return write_outputs(rows, out, meta)


def main(argv=None) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="python -m baselines.size_sweep", description="merge size sweeps")
    p.add_argument("--merge", nargs="+", type=Path, required=True, help="sweep output directories")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    missing = [str(d) for d in args.merge if not (d / "sweep.json").is_file()]
    if missing:
        print(f"size_sweep: error: no sweep.json in {', '.join(missing)}", file=sys.stderr)
        return 2
    try:
        written = merge(args.merge, args.out)
    except ValueError as exc:
        print(f"size_sweep: error: {exc}", file=sys.stderr)
        return 2
    print(format_table(json.loads(written[0].read_text())["episodes"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
