"""``teleop reproduce`` (issue 18, item 5): the report against the papers' figures.

The default suite runs ``imu-cwr --quick`` (about 100 s on 2 loaded cores: one recorded
circle, 13 replays, 6 pick-and-place trials); ``all --quick`` adds the Leap peg-in-hole
and is marked slow.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from teleop_papers import paper, reproduce


def _ellipse(a: float, b: float, n: int = 2000) -> np.ndarray:
    """An ellipse with semi-axes a (along (1, 1, 0)/√2) and b (along z), m."""
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    u, v = np.array([1.0, 1.0, 0.0]) / math.sqrt(2), np.array([0.0, 0.0, 1.0])
    return np.outer(a * np.cos(t), u) + np.outer(b * np.sin(t), v) + [0.4, 0.0, 0.3]


def test_size_and_shape_definitions_on_an_ellipse():
    """extent: √(2a · 2b) and a / b; rms: 2 √((a² + b²) / 2) and a / b (closed forms)."""
    a, b = 0.08, 0.05
    r = reproduce.size_shape(_ellipse(a, b))
    assert r["extent_size"] == pytest.approx(math.sqrt(4 * a * b), rel=1e-4)
    assert r["extent_shape"] == pytest.approx(a / b, rel=1e-4)
    assert r["rms_size"] == pytest.approx(2 * math.sqrt((a * a + b * b) / 2), rel=1e-4)
    assert r["rms_shape"] == pytest.approx(a / b, rel=1e-4)
    circle = reproduce.size_shape(_ellipse(a, a))
    assert circle["rms_size"] == pytest.approx(2 * a, rel=1e-4)


def test_bad_jobs_and_out_are_one_line_errors(tmp_path, capsys):
    assert reproduce.main(["imu-cwr", "--jobs", "0", "--out", str(tmp_path)]) == 2
    assert capsys.readouterr().err.strip() == \
        "teleop reproduce: --jobs 0: must be at least 1"
    afile = tmp_path / "file"
    afile.write_text("x")
    assert reproduce.main(["imu-cwr", "--out", str(afile / "sub")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(afile / "sub") in err[0], err


def _check_report(out, pngs: list[str], figures: list[str]) -> dict[str, list[str]]:
    text = (out / "REPORT.md").read_text(encoding="utf-8")
    rows = {}
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("| ") and len(cells) == 4 and cells[0] != "figure":
            rows[cells[0]] = cells[1:]
    for fig in figures:
        hits = [k for k in rows if k.startswith(fig)]
        assert hits, (fig, list(rows))
        for k in hits:
            theirs, ours, verdict = rows[k]
            assert theirs and ours and ours != "nan", (k, rows[k])
            assert re.match(r"(matches|same trend|differs|time matches|time differs)",
                            verdict), (k, verdict)
            assert not verdict.startswith("differs") or verdict.startswith("differs:"), \
                (k, verdict)  # every "differs" gives its reason
    for name in pngs:
        png = out / name
        assert png.stat().st_size > 1000 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", png
        assert f"]({name})" in text, name
    return rows


def test_imu_cwr_quick_writes_the_report_and_figures(tmp_path):
    """Tables 4, 5 and 6 each have rows with paper, ours and a verdict; the paper's
    figures are the ones in PAPERS.md; Table 4's trend holds (size rising, 5:5 nearest
    1: Table 4's text)."""
    assert reproduce.main(["imu-cwr", "--quick", "--jobs", "2", "--out", str(tmp_path)]) == 0
    rows = _check_report(tmp_path, ["fig6_overlays.png", "tables4_5.png", "table6.png"],
                         ["Table 4 size", "Table 4 shape", "Table 5 size", "Table 5 shape",
                          "Table 5 3:5", "Table 5 4:6", "Table 6 6:6", "Table 6 5:3",
                          "Table 6: time falls"])
    assert rows["Table 4 size ratio"][0] == "0.05–1.33"
    assert rows["Table 6 6:6 time, touch, out"][0] == \
        f"{np.mean(paper.TABLE_6[(6, 6)][0]):.0f} s, 4/4, 2/4"
    assert rows["Table 4: size rises with the scale, 5:5 nearest 1"][2] == "same trend"
    assert (tmp_path / "data" / "circle.mcap").stat().st_size > 0
    assert len(list((tmp_path / "data").glob("circle-*-*.mcap"))) == len(reproduce.PAIRS)


@pytest.mark.slow
def test_all_quick_adds_fig_11(tmp_path):
    assert reproduce.main(["all", "--quick", "--out", str(tmp_path)]) == 0
    _check_report(tmp_path, ["fig6_overlays.png", "tables4_5.png", "table6.png",
                             "fig11_phases.png"],
                  ["Table 4 size", "Table 5 size", "Table 6 5:5", "Fig. 11 grab",
                   "Fig. 11 move", "Fig. 11 insert", "Fig. 11 longest"])
