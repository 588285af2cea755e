"""Learned policies against the expert and the simple baselines on held-out seeds (``python -m training.compare``).

Every policy runs deterministically on the same seeds ``--seed ... --seed + episodes - 1``
(held out: the command refuses seeds that any model's ``config.json`` lists as training
seeds) on the env the first model was trained on (its ``config.json``; ``--env KEY=VALUE``
overrides fields, e.g. ``max_cycles``). Rollout, metrics, statistic and files are those
of ``baselines.evaluation`` (docs/evaluation.md). Writes to ``--out``:

* ``summary.json``: per policy, every episode's metric record and, per metric, the mean,
  95 % confidence interval (Student t), n, min and max;
* ``summary.csv``: one row per (policy, seed); ``summary.md``: metric x policy table,
  ``mean [95 % CI]``;
* ``metrics_over_time.png``: J / J(0), diameter, minimum distance, cumulative collisions
  and polar order over an episode, mean over episodes, one line per policy;
* ``training_curves.png``: each model's ``eval_history.csv`` (evaluation metrics against
  training timesteps), when present.

``--sizes 3,10,30,100`` evaluates every policy at each size instead, on
``barswarm_env.sizing.sized_kwargs(N)`` (paper density, every neighbour observed) of the
scenario (``--scenario`` or ``--env scenario=...``, else the first model's, else
``paper_simulation``: the same rule as ``barswarm-eval --sizes``) over the first model's env,
then ``--env``; repeated sizes are refused; it writes ``sweep.json``, ``sweep.csv``,
``sweep.md`` (one row per size and policy) and ``sweep_<metric>.png`` (each metric
against N). A model whose observation layout does not fit a size (an MLP trained
with K neighbour slots, where N - 1 != K) is not run there: the command prints the
reason and the table has a row ``not run: ...``; a model that fits no size is an error.

``--shield`` runs every model and baseline wearing the safety filter (``baselines.safety``),
named ``<name>+shield``; a baseline named ``expert+shield`` wears it without the flag.

``--out`` must be new or empty (``--overwrite`` replaces only ``RESULT_FILES``). Each
finished episode is appended to ``episodes.jsonl`` as it ends; if a later one fails,
the summary of the finished episodes is still written (``"complete": false``). Every
error is one line on stderr, exit status 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from barswarm_env import barswarm_v0, make_config
from barswarm_env.overrides import parse_env_overrides
from baselines.evaluation import Entry, EpisodeError, evaluate, named_entry
from baselines.evaluation.command_line import OneLineParser, fail
from baselines.evaluation.options import add_run_options, check_run_options
from baselines.evaluation.out_dirs import results_dir
from baselines.evaluation.rollout import shielded_entry
from baselines.evaluation.sizes import SWEEP_FILES, plan_sizes, write_sweep
from baselines.evaluation.writers import episode_logger, read_csv, write_outputs, write_summary
from baselines.policies import POLICIES, SHIELD_SUFFIX, base_name

DEFAULT_BASELINES = "expert,point_mass,random,idle"
PROG = "training.compare"
EPISODES_NAME = "episodes.jsonl"
#: What compare writes into --out (patterns; --overwrite removes only these).
RESULT_FILES = (
    r"summary\.(json|csv|md)",
    r"episodes\.jsonl",
    r"metrics_over_time\.png",
    r"training_curves\.png",
    *SWEEP_FILES,
)


class CompareError(Exception):
    """A user error: printed as one line, exit status 2."""


# ------------------------------------------------------------------ policies
def model_entry(path, name: str | None = None) -> Entry:
    """A trained model (SB3, RLlib or BenchMARL); loaded once per env (deterministic: the seed does not matter)."""
    from .benchmarl.policy import is_benchmarl_run
    from .rllib.policy import is_rllib_checkpoint
    from .sb3 import policy as loader

    if is_rllib_checkpoint(path):
        from .rllib import policy as loader  # same functions; Ray loads only for an RLlib checkpoint
    elif is_benchmarl_run(path):
        from .benchmarl import policy as loader  # a BenchMARL export (training.benchmarl.policy)
    try:
        run_dir, model = loader.resolve_model(path)
        run_config = loader.read_run_config(run_dir)
    except (OSError, ValueError) as exc:
        raise CompareError(str(exc)) from None
    cache = {}

    def build(env, seed=0):
        if id(env) not in cache:
            cache.clear()
            cache[id(env)] = loader.load_policy(model, env=env)
        return cache[id(env)]

    return Entry(name or run_dir.name, build, run_dir, run_config)


def model_entries(paths, names) -> list[Entry]:
    entries = [model_entry(p, names[k] if k < len(names) else None) for k, p in enumerate(paths)]
    taken = set()
    for k, e in enumerate(entries):
        if e.name in taken or e.name in POLICIES:
            e.name = f"{e.name}_{k}"
        taken.add(e.name)
    return entries


def training_seed_ranges(run_config: dict) -> list[tuple[int, int]]:
    seeds = run_config.get("training_seeds", {})
    ranges = [tuple(r) for r in seeds.get("rollouts", []) if r]
    if seeds.get("demonstrations"):
        ranges.append(tuple(seeds["demonstrations"]))
    return ranges


def check_held_out(seeds: range, entries) -> None:
    """Refuse evaluation seeds that a model trained on."""
    for e in entries:
        if e.run_config is None:
            continue
        for lo, hi in training_seed_ranges(e.run_config):
            if lo <= seeds[-1] and seeds[0] <= hi:
                raise CompareError(
                    f"seeds {seeds[0]}..{seeds[-1]} overlap the training seeds {lo}..{hi} of model {e.name!r}: "
                    "choose held-out seeds with --seed"
                )


# ------------------------------------------------------------------- outputs
def plot_training_curves(entries, path: Path) -> Path | None:
    from baselines.evaluation.plots import plot_history

    from .sb3.callbacks import HISTORY_NAME

    histories = {}
    for e in entries:
        if e.run_dir is not None and (e.run_dir / HISTORY_NAME).is_file():
            rows = read_csv(e.run_dir / HISTORY_NAME)
            if rows:
                histories[e.name] = {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}
    if not histories:
        return None
    return plot_history(histories, path, "evaluation during training (deterministic, held-out seeds)")


def trained_with_shield(entries) -> dict[str, dict]:
    """The models trained with the safety filter in the loop: name -> their ``config.json["shield"]``."""
    from .core.shield import RECORD_KEY

    return {e.name: e.run_config[RECORD_KEY] for e in entries if e.run_config and e.run_config.get(RECORD_KEY)}


def shield_note(entries) -> str:
    """One line naming the models trained with the filter, and whether this evaluation wears it ('' if none)."""
    trained = trained_with_shield(entries)
    if not trained:
        return ""
    worn = [n for n in trained if n.endswith(SHIELD_SUFFIX)]
    bare = [n for n in trained if not n.endswith(SHIELD_SUFFIX)]
    parts = [f"evaluated with the filter: {', '.join(worn)}"] if worn else []
    parts += [f"evaluated without it: {', '.join(bare)} (--shield evaluates with it)"] if bare else []
    return "trained with the safety filter in the loop; " + "; ".join(parts)


def meta(entries, config, seeds) -> dict:
    models = {e.name: str(e.run_dir) for e in entries if e.run_dir is not None}
    out = {"env": config.to_dict(), "seeds": [seeds[0], seeds[-1]], "models": models}
    return {**out, "trained_with_shield": trained_with_shield(entries)}


# ---------------------------------------------------------------------- CLI
def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog=f"python -m {PROG}", description=__doc__.splitlines()[0])
    p.add_argument("--models", nargs="*", default=[], metavar="PATH", help="SB3 runs or model.zip files, RLlib runs")
    p.add_argument("--names", nargs="*", default=[], help="labels of the models (default: run directory names)")
    p.add_argument(
        "--baselines",
        default=DEFAULT_BASELINES,
        help="comma-separated baselines.policies names, or 'none' (default: %(default)s)",
    )
    p.add_argument(
        "--scenario",
        default=None,
        help="scenario of the env (default: the first model's, else paper_simulation); with --sizes the scenario "
        "sized_kwargs(N) scales; --env scenario=... wins",
    )
    p.add_argument(
        "--shield",
        action="store_true",
        help="every model and baseline wears the safety filter (named <name>+shield; docs/safety-filter.md)",
    )
    add_run_options(p, episodes=20, out_required=True)
    return p


def _user_errors(fn, *args):
    """``fn(*args)`` with its ValueError / TypeError / OSError as a CompareError."""
    try:
        return fn(*args)
    except (ValueError, TypeError, OSError) as exc:
        raise CompareError(" ".join(str(exc).split())) from None


def prepare(args):
    """Validated ``(entries, plan, seeds, skipped)``; ``plan`` is one ``(config, entries)`` per size."""
    sizes = _user_errors(check_run_options, args)
    baselines = [] if args.baselines == "none" else [b.strip() for b in args.baselines.split(",") if b.strip()]
    for b in baselines:
        if base_name(b) not in POLICIES:
            choices = ", ".join(POLICIES)
            raise CompareError(f"unknown baseline {b!r}: choose from {choices} (each also as <name>{SHIELD_SUFFIX})")
    entries = model_entries(args.models, args.names)
    if not entries and not baselines:
        raise CompareError("nothing to compare: give --models and/or --baselines")
    overrides = env_overrides(args)
    seeds = range(args.seed, args.seed + args.episodes)
    check_held_out(seeds, entries)
    entries.extend(named_entry(b) for b in baselines)
    if args.shield:
        entries = [e if e.name.endswith(SHIELD_SUFFIX) else shielded_entry(e) for e in entries]
    models = entries[: len(entries) - len(baselines)]
    if sizes is None:
        env_dict = dict(models[0].run_config["env"]) if models else {"scenario": "paper_simulation"}
        config = _user_errors(lambda: make_config(**{**env_dict, **overrides}))
        probe = barswarm_v0.parallel_env(config=config)
        for e in models:  # LayoutMismatchError, a damaged or missing file: one line
            _user_errors(e.build, probe, 0)
        plan, skipped = [(config, entries)], []
    else:
        plan, skipped = plan_by_size(args, sizes, models, entries, overrides)
    _user_errors(results_dir, args.out, args.overwrite, RESULT_FILES)  # last: nothing removed unless all is fine
    return entries, plan, seeds, skipped


def env_overrides(args) -> dict:
    """``--scenario``, then ``--env KEY=VALUE`` (which wins): overrides of the models' env or of the sizing rule."""
    overrides = _user_errors(parse_env_overrides, args.env)
    if args.scenario is not None:
        overrides = {"scenario": args.scenario, **overrides}
    if args.sizes is not None and "n_bars" in overrides:
        raise CompareError("--env n_bars=... and --sizes are exclusive: --sizes sets the number of bars")
    return overrides


def plan_by_size(args, sizes, models, entries, overrides):
    """``--sizes``: the plan per size and the (size, model) pairs that do not fit; a model fitting none is an error."""
    from .core.layout import LayoutMismatchError

    base = dict(models[0].run_config["env"]) if models else {}
    plan, skipped = _user_errors(plan_sizes, sizes, entries, base, overrides, (LayoutMismatchError,))
    for e in models:
        missed = [s["n_bars"] for s in skipped if s["policy"] == e.name]
        if len(missed) == len(sizes):
            reason = next(s["reason"] for s in skipped if s["policy"] == e.name)
            raise CompareError(f"model {e.name!r} fits none of the sizes {args.sizes}: {reason}")
        if missed:
            reason = next(s["reason"] for s in skipped if s["policy"] == e.name)
            print(f"{PROG}: {e.name} not run at N = {', '.join(map(str, missed))}: {reason}")
    return plan, skipped


def run_sizes(args, entries, plan, seeds, skipped) -> int:
    sizes = [config.n_bars for config, _ in plan]
    info = {
        "sizes": sizes,
        "policies": [e.name for e in entries],
        "seeds": [seeds[0], seeds[-1]],
        "overrides": env_overrides(args),
        "models": {e.name: str(e.run_dir) for e in entries if e.run_dir is not None},
        "env": {config.n_bars: config.to_dict() for config, _ in plan},
        "trained_with_shield": trained_with_shield(entries),
    }
    log = episode_logger(args.out / EPISODES_NAME)
    try:
        episodes = evaluate(plan, seeds, not args.no_progress, log, keep_records=False)
    except EpisodeError as exc:
        write_sweep([e.row for e in exc.episodes], args.out, {**info, "complete": False, "error": str(exc)}, skipped)
        return fail(PROG, f"{exc}; the {len(exc.episodes)} finished episodes are in {args.out / 'sweep.json'}")
    written = write_sweep([e.row for e in episodes], args.out, {**info, "complete": True}, skipped)
    curves = plot_training_curves(entries, args.out / "training_curves.png")
    print(f"sizes {sizes}, {len(seeds)} held-out episodes per size and policy, seeds {seeds[0]}..{seeds[-1]}")
    if shield_note(entries):
        print(shield_note(entries))
    print((args.out / "sweep.md").read_text(), end="")
    print("wrote " + ", ".join(str(p) for p in [*written, *([curves] if curves else [])]))
    return 0


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        entries, plan, seeds, skipped = prepare(args)
    except CompareError as exc:
        return fail(PROG, exc)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.sizes is not None:
        return run_sizes(args, entries, plan, seeds, skipped)
    ((config, _),) = plan
    try:
        episodes = evaluate(plan, seeds, not args.no_progress, episode_logger(args.out / EPISODES_NAME))
    except EpisodeError as exc:
        done = len(exc.episodes)
        write_summary(args.out, [e.row for e in exc.episodes], meta(entries, config, seeds), error=str(exc))
        where = f"the {done} finished episodes are in {args.out / EPISODES_NAME} and {args.out / 'summary.json'}"
        return fail(PROG, f"{exc}; {where if done else 'no episode finished'}")
    written = write_outputs(episodes, args.out, meta(entries, config, seeds), "metrics_over_time.png")
    curves = plot_training_curves(entries, args.out / "training_curves.png")
    written += [curves] if curves else []
    print(
        f"{config.n_bars} bars, scenario {config.scenario}, {len(seeds)} held-out episodes x "
        f"{config.max_cycles} steps, seeds {seeds[0]}..{seeds[-1]}"
    )
    if shield_note(entries):
        print(shield_note(entries))
    print((args.out / "summary.md").read_text(), end="")
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


if __name__ == "__main__":
    sys.exit(main())
