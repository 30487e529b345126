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
