"""bench_step's load-robust ratios: the median over rounds of the per-round ratio, beside the fastest replays' ratio
(computed from per-round times set by hand, not from timings)."""

import pytest

from benchmarks import bench_step


def recorded_case(scenario: str = "random", topology: str = "complete") -> bench_step.Case:
    """A short recorded episode at N = 3, never replayed: its per-round times are set by the test."""
    return bench_step.Case(3, topology, "bar", "random", budget=0.0, min_steps=5, scenario=scenario)


def set_times(case: bench_step.Case, **times) -> None:
    """The seconds of every round's replays, by part (``bench_step.REPLAYS``)."""
    assert set(times) == set(bench_step.REPLAYS)
    case.times = {part: list(values) for part, values in times.items()}


def test_median_ratio_is_the_median_of_the_per_round_ratios():
    # rounds' ratios 3.0, 2.5, 2.0, 4.0, 2.5: median 2.5 (the fastest of each side, 1.0 and 0.4, give 2.5 too here)
    assert bench_step.median_ratio([3.0, 5.0, 8.0, 4.0, 1.0], [1.0, 2.0, 4.0, 1.0, 0.4]) == 2.5
    assert bench_step.median_ratio([3.0, 2.0], [1.0, 2.0]) == 2.0  # an even count: the mean of the middle two
    assert bench_step.median_ratio([7.0], [2.0]) == 3.5
    for numerators, denominators in (([1.0, 2.0], [1.0]), ([], [])):
        with pytest.raises(ValueError, match="rounds: need as many, >= 1"):
            bench_step.median_ratio(numerators, denominators)


def test_row_gives_the_fastest_replays_ratio_and_the_median_of_the_rounds():
    case = recorded_case()
    steps = len(case.commands)
    # round 2 is slow for the env, round 3 for the floor: the fastest env (round 1, 4.0) over the fastest floor
    # (round 1, 2.0) is 2.0; the rounds' own ratios are 2.0, 3.0, 1.5: median 2.0
    set_times(case, env=[4.0, 9.0, 6.0], array=[3.0, 3.5, 3.2], floor=[2.0, 3.0, 4.0], advance_floor=[1.5, 1.6, 1.7])
    row = case.row()
    assert row["rounds"] == 3 and row["steps"] == steps
    assert row["step_us"] == pytest.approx(1e6 * 4.0 / steps) and row["floor_us"] == pytest.approx(1e6 * 2.0 / steps)
    assert row["step_array_us"] == pytest.approx(1e6 * 3.0 / steps)
    assert row["advance_floor_us"] == pytest.approx(1e6 * 1.5 / steps)
    assert row["step_over_floor"] == 2.0 and row["dict_over_array"] == pytest.approx(4.0 / 3.0)
    assert row["step_over_floor_median"] == 2.0

    case = recorded_case()
    # a slow spell over the env's fastest round: the fastest replays give 4.0 / 1.0 = 4.0, the rounds 2.0, 2.0, 8.0
    set_times(case, env=[4.0, 6.0, 8.0], array=[1.0] * 3, floor=[2.0, 3.0, 1.0], advance_floor=[1.0] * 3)
    row = case.row()
    assert row["step_over_floor"] == 4.0 and row["step_over_floor_median"] == 2.0


def test_orchard_row_takes_the_median_of_the_orchards_step_over_the_plain_step_of_the_same_round():
    plain, orchard = recorded_case(), recorded_case(bench_step.ORCHARD["scenario"])
    steps = len(plain.commands)
    # the orchard's rounds over the plain ones': 1.5, 1.2, 1.1, 1.4, 1.3 (median 1.3); fastest over fastest: 5.0 / 4.0
    set_times(plain, env=[10.0, 5.0, 4.0, 5.0, 6.0], array=[1.0] * 5, floor=[2.0] * 5, advance_floor=[1.0] * 5)
    set_times(orchard, env=[15.0, 6.0, 4.4, 7.0, 7.8], array=[1.0] * 5, floor=[2.0] * 5, advance_floor=[1.0] * 5)
    row = bench_step.orchard_row(plain, orchard)
    assert row["scenario"] == bench_step.ORCHARD["scenario"] and row["trunks"] == 220
    assert row["plain_step_us"] == pytest.approx(1e6 * 4.0 / steps)
    assert row["plain_floor_us"] == pytest.approx(1e6 * 2.0 / steps)
    assert row["step_over_plain_median"] == pytest.approx(1.3)
    assert row["step_us"] / row["plain_step_us"] == pytest.approx(1.1)  # the fastest replays' ratio


def hand_row(topology: str, scenario: str = "random", **values) -> dict:
    """A row of ``bench_step``'s keys that ``ratios`` reads, with the given values."""
    row = {"n_bars": 10, "topology": topology, "embodiment": "bar", "actions": "random", "scenario": scenario}
    row.update(backend="numba", step_us=50.0, step_array_us=40.0, dict_over_array=1.25, agent_steps_per_s=1.0)
    row.update(floor_us=25.0, policy_us=0.0)
    row.update(step_over_floor=2.1, step_over_floor_median=1.9)
    row.update(values)
    return row


def test_ratios_carry_each_median_beside_its_ratio_and_the_targets_keep_their_keys():
    rows = [
        hand_row("complete"),
        hand_row("proximity", step_over_floor=2.6, step_over_floor_median=2.4),
        hand_row("complete", bench_step.ORCHARD["scenario"], step_us=70.0, plain_step_us=50.0,
                 step_over_plain_median=1.2),
    ]  # fmt: skip
    out = bench_step.ratios(rows, {})
    assert out["n10_complete_step_over_floor"] == 2.1 and out["n10_complete_step_over_floor_median"] == 1.9
    assert out["n10_proximity_step_over_floor"] == 2.6 and out["n10_proximity_step_over_floor_median"] == 2.4
    assert out["orchard_n10_complete_random_step_over_plain"] == pytest.approx(1.4)
    assert out["orchard_n10_complete_random_step_over_plain_median"] == 1.2
    targets = {t["key"]: t for t in bench_step.targets(out)}
    assert set(targets) == {
        "n10_complete_step_over_floor", "n10_proximity_step_over_floor", "n10_complete_dict_over_array_step",
        "n10_proximity_dict_over_array_step", "orchard_n10_complete_random_step_over_plain",
    }  # fmt: skip
    assert not targets["n10_complete_step_over_floor"]["met"]  # 2.1 > 2: the fastest replays' ratio, not the median
    assert not targets["orchard_n10_complete_random_step_over_plain"]["met"]
    table = bench_step.format_table(rows).splitlines()
    assert table[0].split()[10:16] == ["x", "floor", "med", "x", "plain", "med"]
    assert table[1].split()[8:10] == ["2.10", "1.90"] and table[3].split()[8:12] == ["2.10", "1.90", "1.40", "1.20"]
