"""The source-document figures are produced and carry the numbers they show.

Figure content is checked on the pixels (each curve's colour is really drawn), not by file size.
"""

import numpy as np
import pytest

from vehgym.plots.wheel_slip import figure_equilibria, figure_friction_curves


def colour_pixels(png, colour: str, tol: float = 0.02) -> int:
    """Number of pixels of ``png`` within ``tol`` (per RGB channel) of matplotlib ``colour``."""
    import matplotlib.colors as mcolors
    import matplotlib.image as mimg

    img = mimg.imread(png)[..., :3]
    rgb = np.array(mcolors.to_rgb(colour))
    return int(np.count_nonzero(np.all(np.abs(img - rgb) <= tol, axis=-1)))


def test_wheel_slip_figures(tmp_path):
    peaks = figure_friction_curves(tmp_path / "mu.png")
    # spec §2.3 table (derived from Table 2.1): peak slips λ*
    assert peaks == pytest.approx(
        {"dry_asphalt": 0.1700, "wet_asphalt": 0.1307, "cobblestone": 0.3995, "snow": 0.0605},
        abs=5e-4,
    )
    for c in ("C0", "C1", "C2", "C3"):  # one drawn curve per surface
        assert colour_pixels(tmp_path / "mu.png", c) > 300, c
    eq = figure_equilibria(tmp_path / "eq.png", T_b=600.0)
    assert list(eq.values()) == pytest.approx([0.109, 0.238], abs=1e-3)  # spec §2.4
    assert colour_pixels(tmp_path / "eq.png", "C0") > 300  # the equilibrium-torque curve
    assert colour_pixels(tmp_path / "eq.png", "g", 0.1) > 20  # stable marker
    assert colour_pixels(tmp_path / "eq.png", "r", 0.1) > 10  # unstable marker


def test_empc_paper_figures(tmp_path):
    from vehgym.plots.truck_empc import paper_figures

    stats = paper_figures(tmp_path)
    # answered by the law; the few others are walk misses the implicit QP answers (issue 12)
    assert stats["paper_coverage"] >= 0.99 and stats["regions"] > 100
    assert (tmp_path / "fig7_partition.png").exists() and (tmp_path / "fig8_regions.png").exists()
