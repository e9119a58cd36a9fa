"""The papers' reported figures (``PAPERS.md``), pairs ε_l:ε_a, linear first."""

from __future__ import annotations

TABLE_4 = {(1, 1): (0.05, 0.99), (3, 3): (0.43, 1.13), (5, 5): (0.99, 1.07),
           (6, 6): (1.17, 1.05), (7, 7): (1.33, 0.98)}
"""Noh et al. 2024, Table 4: (ε_l, ε_a) -> (size ratio, shape ratio)."""
TABLE_5 = {(3, 5): (0.32, 1.30), (4, 5): (0.57, 1.23), (5, 5): (1.00, 1.19),
           (5, 4): (1.16, 1.14), (5, 3): (1.21, 1.11),
           (4, 6): (0.47, 1.29), (5, 6): (0.79, 1.26), (6, 6): (1.21, 1.25),
           (6, 5): (1.35, 1.17), (6, 4): (1.56, 1.11)}
"""Noh et al. 2024, Table 5 (both rows): (ε_l, ε_a) -> (size ratio, shape ratio)."""
TABLE_5_ROWS = ([(3, 5), (4, 5), (5, 5), (5, 4), (5, 3)],
                [(4, 6), (5, 6), (6, 6), (6, 5), (6, 4)])


def _s(mmss: str) -> float:
    m, s = mmss.split(":")
    return 60.0 * int(m) + int(s)


TABLE_6 = {
    (6, 6): ([_s(t) for t in ("04:19", "02:56", "02:49", "02:19")], 4, 2),
    (6, 5): ([_s(t) for t in ("03:45", "04:12", "03:01", "03:04")], 2, 1),
    (6, 4): ([_s(t) for t in ("05:11", "04:33", "03:09", "03:18")], 0, 1),
    (5, 5): ([_s(t) for t in ("04:52", "04:03", "04:29", "04:01")], 0, 1),
    (5, 4): ([_s(t) for t in ("03:43", "05:20", "03:18", "03:46")], 1, 1),
    (5, 3): ([_s(t) for t in ("05:07", "05:10", "05:05", "05:15")], 3, 0),
}
"""Noh et al. 2024, Table 6: (ε_l, ε_a) -> (the four trial times (s), trials with a touch
violation of 4, trials out of the boundary of 4)."""

FIG_11 = {"grab": (62.72, 10.51), "move": (36.19, 8.41), "insert": (39.74, 9.48)}
"""The Leap gesture paper, Fig. 11: phase -> (mean, SD) over ten sets by two operators (s)."""
