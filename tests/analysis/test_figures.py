"""The report figures as a jamming-gripper paper draws them, checked on the rendered figure: repeats as points,
median with interquartile range (no bars from zero), a scatter-weighted fit with its band, the grain in the
title, legends that never cover the data, and the live view's phase names and colours."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from matplotlib.collections import PolyCollection
from matplotlib.container import ErrorbarContainer

from jamrig.campaign import parse_campaign
from jamrig.campaign.runner import run_campaign
from jamrig.palette import phase_label, phase_rgb01
from jamrig.protocol.contract import CYCLE_PHASES
from jamrig_analysis.figures import holding_force_fig, trace_fig
from jamrig_analysis.stats import linear_fit, setpoint_table, weighted_linear_fit

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def heteroscedastic(seed: int = 4) -> pd.DataFrame:
    """Repeats whose scatter grows from 0.003 N to 6 N with vacuum, the noisy end biased high."""
    rng = np.random.default_rng(seed)
    rows = []
    for sp, sd in ((0.0, 0.003), (20.0, 0.05), (40.0, 0.3), (60.0, 2.0), (85.0, 6.0)):
        for r in range(9):
            rows.append({"setpoint_kpa": sp, "repeat": r + 1,
                         "peak_force_n": 0.1 + 0.3 * sp + rng.normal(0.0, sd) + (4.0 if sp == 85.0 else 0.0)})
    return pd.DataFrame(rows)


def overlaps(a, b) -> bool:
    return not (a.x1 <= b.x0 or b.x1 <= a.x0 or a.y1 <= b.y0 or b.y1 <= a.y0)


def test_the_weighted_fit_follows_the_precise_repeats() -> None:
    c = heteroscedastic()
    ols = linear_fit(c["setpoint_kpa"].to_numpy(), c["peak_force_n"].to_numpy())
    wls = weighted_linear_fit(c["setpoint_kpa"].to_numpy(), c["peak_force_n"].to_numpy())
    assert wls.weighted and not ols.weighted
    assert abs(wls.intercept_n - 0.1) < abs(ols.intercept_n - 0.1)
    assert abs(wls.slope_n_per_kpa - 0.3) < abs(ols.slope_n_per_kpa - 0.3)
    assert wls.band_n(0.0) < wls.band_n(85.0)  # the band is narrow where the data are precise


def test_holding_force_figure_draws_what_a_paper_draws() -> None:
    c = heteroscedastic()
    table = setpoint_table(c)
    fit = weighted_linear_fit(c["setpoint_kpa"].to_numpy(), c["peak_force_n"].to_numpy())
    fig = holding_force_fig(c, table, fit, "holding force vs vacuum: 2.5 mm borosilicate glass, matte")
    fig.canvas.draw()
    ax = fig.axes[0]
    assert not ax.patches  # no bars from zero
    bars = next(cont for cont in ax.containers if isinstance(cont, ErrorbarContainer))
    np.testing.assert_allclose(bars.lines[0].get_ydata(), table["median_n"])
    lows = [seg[0][1] for seg in bars.lines[2][0].get_segments()]
    highs = [seg[1][1] for seg in bars.lines[2][0].get_segments()]
    np.testing.assert_allclose(lows, table["q1_n"])
    np.testing.assert_allclose(highs, table["q3_n"])
    assert len(ax.collections[0].get_offsets()) == len(c)  # every repeat a point
    assert any(isinstance(col, PolyCollection) for col in ax.collections)  # the fit's band
    texts = [t.get_text() for t in fig.legends[0].get_texts()]
    assert any("weighted by repeat scatter" in t for t in texts) and any("interquartile" in t for t in texts)
    assert "borosilicate glass, matte" in ax.get_title()
    assert not overlaps(fig.legends[0].get_window_extent(), ax.get_window_extent())


def test_trace_figure_uses_the_live_views_phases_and_keeps_its_legend_off_the_data() -> None:
    t = np.linspace(0, 30, 3000)
    phase = np.repeat(np.array(CYCLE_PHASES), 500)
    trace = pd.DataFrame({"t_s": t, "force_n": np.sin(t), "pressure_kpa": 20 + 20 * np.sin(t / 3),
                          "phase": phase})
    fig = trace_fig(trace, 10.0, 1.0, "typical cycle")
    fig.canvas.draw()
    ax = fig.axes[0]
    texts = [tx.get_text() for tx in fig.legends[0].get_texts()]
    assert [phase_label(p) for p in CYCLE_PHASES] == texts[:len(CYCLE_PHASES)]
    spans = ax.patches
    assert [tuple(np.round(sp.get_facecolor()[:3], 3)) for sp in spans] == [
        tuple(np.round(phase_rgb01(p), 3)) for p in CYCLE_PHASES]
    assert not overlaps(fig.legends[0].get_window_extent(), ax.get_window_extent())


def test_the_live_view_names_phases_as_the_figures_do() -> None:
    from jamrig.gui.plots import phase_legend_html

    html = phase_legend_html()
    assert all(phase_label(p) in html for p in CYCLE_PHASES)


@pytest.fixture(scope="module")
def two_grains(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    out = []
    for grain in ("polished", "matte"):
        text = (EXAMPLES / f"paper-2.5mm-{grain}.toml").read_text()
        lines = []
        for line in text.splitlines():
            if line.startswith("setpoints_kpa"):
                line = "setpoints_kpa = [10.0, 60.0]"
            elif line.startswith("repeats"):
                line = "repeats = 3"
            elif line.startswith("settle_s"):
                line = "settle_s = 0.3"
            lines.append(line)
        path = tmp_path_factory.mktemp(grain) / f"{grain}.h5"
        assert run_campaign(parse_campaign("\n".join(lines)), path, backend="sim", seed=1).ended == "complete"
        out.append(path)
    return out


def test_compare_puts_campaigns_on_one_axis(two_grains: list[Path], tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "jamrig", "compare", *map(str, two_grains), "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    table = pd.read_csv(tmp_path / "compare.csv")
    assert sorted(table["campaign"].unique()) == ["2.5 mm borosilicate glass, matte · paper 2.5 mm matte",
                                                   "2.5 mm borosilicate glass, polished · paper 2.5 mm polished"]
    matte = table[table["campaign"].str.contains("matte")].set_index("setpoint_kpa")["median_n"]
    polished = table[table["campaign"].str.contains("polished")].set_index("setpoint_kpa")["median_n"]
    assert (matte > polished).all()  # the paper: matte grips harder than polished
    assert (tmp_path / "compare.png").stat().st_size > 10_000
    one = subprocess.run([sys.executable, "-m", "jamrig", "compare", str(two_grains[0]), "--out", str(tmp_path)],
                         capture_output=True, text=True, timeout=120)
    assert one.returncode == 1 and "two or more" in one.stderr
