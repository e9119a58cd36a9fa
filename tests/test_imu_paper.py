"""Paper reproduction (Noh et al. 2024) with simulated operators: Tables 4–5 trends, Table 6.

Short versions run in the default suite on the ``point`` backend at a 10 ms period; the
full tables (``kinematic`` backend, 2 ms) and the pick-place study are marked slow. Pairs
are ε_l:ε_a, linear first, as the paper prints them (PAPERS.md); the mapping is eq. 15 as
written (``twist_frame = "eq15"``, the default).
``bench/cwr.py tables`` / ``bench/cwr.py table6`` print the same studies in the paper's layout.
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _bench():
    """``bench/cwr.py`` as the module ``cwr``, importable by the Table 6 study's spawned
    workers too (they get this sys.path; the bench folder goes last, shadowing nothing)."""
    bench = str(ROOT / "bench")
    if bench not in sys.path:
        sys.path.append(bench)
    return importlib.import_module("cwr")


@pytest.mark.parametrize("frame", ["eq15", "spatial", "hand_point"])
def test_circle_size_ratio_rises_with_scale_and_linear_scale_short(frame):
    """Table 4: size rises with the equal scale; Table 5's left half: at ε_a = 5 it rises
    with ε_l (3:5 < 5:5, paper 0.32 < 1.00). Pairs are (ε_l, ε_a)."""
    cwr = _bench()
    run = lambda el, ea: cwr.circle_ratios(el, ea, laps=1, backend="point",  # noqa: E731
                                           period_s=0.01, twist_frame=frame, prelude_s=2.0)
    r1, r5, r35 = run(1, 1), run(5, 5), run(3, 5)
    assert r1["samples"] > 100
    assert r1["size_ratio"] < r35["size_ratio"] < r5["size_ratio"]
    if frame != "spatial":   # the EEF point follows the model hand at equal scales
        for r in (r1, r5):
            assert abs(r["shape_ratio"] - 1.0) < 0.1, r


@pytest.mark.parametrize("seed", [0, 1])
def test_table6_trade_off_mechanisms_short(seed):
    """Table 6's trade-off in its two halves, through the real chain (imu-sim -> cwr ->
    governor -> point): the same operator brings the TCP 0.3 m (a carry) sooner and with
    fewer clutches at 5:5 than at 5:3 (its hand's range and speed are its own), and its
    hand's noise scatters the held TCP more: by eps_l, 5/3 if the operator corrected none
    of it; more than 1.3x means most of it survives the operator's visual corrections. The
    scatter is millimetres (postural drift of 6 mrad per joint on ~0.3 m segments is 2–4 mm
    at the hand, which 5:5 passes on about 1:1), the size that misses a 10 mm goal margin.
    Pairs are ε_l:ε_a: 5:5 against 3:5 changes the linear scale only. With ``hand_point``,
    where ε_l alone sets the translation; under eq. 15 ε_a's moment dominates the TCP's
    scatter (5:5 4.9 mm, 3:5 5.1 mm, seed 0), so this half of the trade-off is that
    variant's, not eq. 15's (docs/decisions.md)."""
    cwr = _bench()
    big, small = (cwr.reach_and_hold(5, 5, seed, frame="hand_point"),
                  cwr.reach_and_hold(3, 5, seed, frame="hand_point"))
    assert big["latched"] == small["latched"] == []
    assert big["time_s"] < small["time_s"], (big, small)
    assert big["clutches"] < small["clutches"], (big, small)
    assert big["scatter_m"] > 1.3 * small["scatter_m"], (big, small)
    assert big["scatter_m"] > 0.002, big


@pytest.fixture(scope="module")
def eq15_tables():
    return {(r["eps_l"], r["eps_a"]): r["size_ratio"] for r in _bench().tables()}


@pytest.mark.slow
def test_table_4_size_rises_with_scale_and_5_5_is_nearest_one(eq15_tables):
    """Table 4: size rises with the equal scale, and 5:5 is the closest to 1 (paper 0.99;
    note the unit gain ``SKELETON_UNIT_M`` was set from that one figure)."""
    equal = [eq15_tables[s] for s in _bench().EQUAL_SCALES]
    assert all(a < b for a, b in zip(equal, equal[1:], strict=False)), equal
    nearest = min(_bench().EQUAL_SCALES, key=lambda s: abs(eq15_tables[s] - 1.0))
    assert nearest == (5, 5), equal


@pytest.mark.slow
def test_table_5_size_rises_with_the_linear_scale(eq15_tables):
    """Table 5, the left half of both rows: at fixed ε_a the size rises with ε_l
    (3:5 < 4:5 < 5:5, paper 0.32 / 0.57 / 1.00; 4:6 < 5:6 < 6:6, 0.47 / 0.79 / 1.21)."""
    cwr = _bench()
    for grid in (cwr.RATIOS_5, cwr.RATIOS_6):
        left = [eq15_tables[s] for s in grid[:3]]
        assert all(a < b for a, b in zip(left, left[1:], strict=False)), (grid, left)


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason=(
    "Table 5's right half: the paper's size rises as ε_a falls at fixed ε_l (5:5 1.00 < 5:4 "
    "1.16 < 5:3 1.21). Its ten sizes fit size ≈ 0.2 ε_l − 0.1 (ε_a − ε_l) per unit hand, the "
    "twist's moment ω × q opposing the hand's motion; our operator's circle has them aligned "
    "(size ≈ 0.13 ε_l + 0.05 ε_a), so under eq. 15 the size falls with ε_a. Strict: it fails "
    "the day it matches."))
def test_table_5_size_rises_as_the_angular_scale_falls(eq15_tables):
    """Table 5, the right half: size rises left to right, 5:5 -> 5:4 -> 5:3 and 6:6 -> 6:4."""
    cwr = _bench()
    for grid in (cwr.RATIOS_5, cwr.RATIOS_6):
        right = [eq15_tables[s] for s in grid[2:]]
        assert all(a < b for a, b in zip(right, right[1:], strict=False)), (grid, right)


@pytest.mark.slow
def test_table6_pick_place_success_and_trade_off():
    """≥ 90 % success at 5:4 over 20 seeds; Table 6's text: the time falls as ε_l rises (the
    6:x rows faster than the 5:x rows) and 6:6 has the most violations (touch + boundary +
    FORCE_STOP per trial; paper: touches in 4 of 4 trials, Out in 2 of 4)."""
    cwr = _bench()
    assert cwr.table6(20, ratios=[(5, 4)])[0]["success"] >= 0.9
    rows = cwr.table6(8)
    by = {r["ratio"]: r for r in rows}
    t5 = [by[k]["time_s"] for k in ("5:5", "5:4", "5:3")]
    t6 = [by[k]["time_s"] for k in ("6:6", "6:5", "6:4")]
    assert sum(t6) < sum(t5), (t5, t6)
    viol = {k: r["touch"] + r["out"] + r["force_stops"] for k, r in by.items()}
    assert max(viol, key=viol.get) == "6:6", viol
