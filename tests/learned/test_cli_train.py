"""`hrc-localizer train`: one-line errors (missing torch, bad flags); the help text."""
from __future__ import annotations

import importlib.util

import pytest

from hrc_localizer.cli import main


def test_missing_torch_is_a_one_line_error_naming_the_extra(monkeypatch, capsys, tmp_path):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "torch" else real(name, *a))
    rc = main(["train", "--cell", "scenarios/data/paper-lab.toml", "--out", str(tmp_path / "m.onnx")])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert err.count("\n") == 0
    assert "install the training extra: pip install -e '.[train]'" in err


@pytest.mark.parametrize("argv, message", [
    (["--epochs", "0"], "--epochs must be >= 1"),
    (["--out", "model.bin"], "--out must name a .onnx file"),
    (["--scenarios", "task9"], "unknown scenario(s) task9"),
])
def test_bad_flags_are_reported_in_one_line(argv, message, capsys, tmp_path):
    base = {"--cell": "scenarios/data/paper-lab.toml", "--out": str(tmp_path / "m.onnx")}
    for k, v in zip(argv[::2], argv[1::2]):
        base[k] = v
    rc = main(["train", *[x for kv in base.items() for x in kv]])
    err = capsys.readouterr().err
    assert rc == 2 and message in err and err.strip().count("\n") == 0


def test_missing_cell_file(capsys, tmp_path):
    rc = main(["train", "--cell", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "m.onnx")])
    assert rc == 2 and "no such cell file" in capsys.readouterr().err
