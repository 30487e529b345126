"""docs/embedding.md's example runs as written, and the embedded parts are the ones `run` uses."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

DOC = Path(__file__).resolve().parents[2] / "docs" / "embedding.md"


def test_the_documented_embedding_example_runs():
    code = re.search(r"```python\n(.*?)```", DOC.read_text(), re.S).group(1)
    exec(compile(code, str(DOC), "exec"), {})


def test_a_cell_without_robot_is_refused():
    from hrc_localizer.cell import parse_cell
    from hrc_localizer.errors import InputError
    from hrc_localizer.runtime.embedded import EmbeddedSafety
    from tests.hrc_localizer import synth as S
    with pytest.raises(InputError, match=r"no \[robot\] table"):
        EmbeddedSafety.from_cell(parse_cell(S.PAPER_CELL_TOML), method="wls")


def test_an_embedded_monitor_uses_the_shipped_uncertainty_calibration():
    import scenarios
    from hrc_localizer.cell import load_cell
    from hrc_localizer.runtime.embedded import EmbeddedSafety
    from hrc_localizer.uncertainty import load_calibration
    safety = EmbeddedSafety.from_cell(load_cell(scenarios.default_cell_path()), method="wls")
    assert safety.spec.uncertainty == load_calibration().for_method("wls") and not safety.spec.uncertainty.is_identity
