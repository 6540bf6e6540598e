"""The trapezoid-vs-exact I_L table of the README, and what it says, from the plugin's functions."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from airspace_guidance_paper.diagnostics import PSI_DEG, STATES, il_trapezoid_and_exact, table

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_table_is_the_diagnostics_output():
    text = README.read_text()
    start = text.index("<!-- il-error-table -->\n") + len("<!-- il-error-table -->\n")
    end = text.index("<!-- /il-error-table -->")
    assert text[start:end].strip() == table()


def test_trapezoid_is_exact_at_psi_zero_and_understates_turns_towards_the_wall():
    for pos, v0 in STATES:
        trap, exact = il_trapezoid_and_exact(pos, v0, np.array(PSI_DEG))
        zero = PSI_DEG.index(0.0)
        assert abs(trap[zero] - exact[zero]) < 2e-3  # the ray fan's tolerance
        left = np.array(PSI_DEG) > 0.0
        assert (trap[left] < exact[left]).all()
        assert np.all(np.diff(exact[left] - trap[left]) > 0.0)  # the error grows with psi
    trap, exact = il_trapezoid_and_exact(STATES[0][0], STATES[0][1], np.array([30.0]))
    assert exact[0] - trap[0] > 0.25
