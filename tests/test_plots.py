"""The source-document figures are produced (and carry the numbers they show)."""

import pytest

from vehgym.plots.wheel_slip import figure_equilibria, figure_friction_curves


def test_wheel_slip_figures(tmp_path):
    peaks = figure_friction_curves(tmp_path / "mu.png")
    assert set(peaks) == {"dry_asphalt", "wet_asphalt", "cobblestone", "snow"}
    eq = figure_equilibria(tmp_path / "eq.png", T_b=600.0)
    assert list(eq.values()) == pytest.approx([0.109, 0.238], abs=1e-3)  # spec §2.4
    assert (tmp_path / "mu.png").stat().st_size > 10_000 and (
        tmp_path / "eq.png"
    ).stat().st_size > 10_000


def test_empc_paper_figures(tmp_path):
    from vehgym.plots.truck_empc import paper_figures

    stats = paper_figures(tmp_path)
    # answered by the law; the few others are walk misses the implicit QP answers (issue 12)
    assert stats["paper_coverage"] >= 0.99 and stats["regions"] > 100
    assert (tmp_path / "fig7_partition.png").exists() and (tmp_path / "fig8_regions.png").exists()
