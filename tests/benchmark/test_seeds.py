"""--seeds parsing and the training-seed overlap guard."""
import json

import pytest

from hrc_localizer.benchmark.seeds import check_seeds, parse_seeds, training_seeds
from hrc_localizer.errors import InputError


@pytest.mark.parametrize("text, seeds", [("101..103", [101, 102, 103]), ("7", [7]), ("101,105, 109", [101, 105, 109]),
                                         (" 5 .. 5 ", [5])])
def test_parse_seeds(text, seeds):
    assert parse_seeds(text) == seeds


@pytest.mark.parametrize("text", ["", "a", "103..101", "1,,2", "1..", "-3..2", "1,1", "1.5", "0..5000"])
def test_parse_seeds_rejects(text):
    with pytest.raises(InputError):
        parse_seeds(text)


def test_default_split_is_guarded(tmp_path):
    # learned's default training (1-6) and validation (7-8) seeds are refused even with no manifest
    with pytest.raises(InputError, match="training"):
        check_seeds([3, 101], models_dir=tmp_path)
    assert check_seeds([101, 102, 103], models_dir=tmp_path) == []


def test_manifest_seeds_are_guarded(tmp_path):
    (tmp_path / "geo.json").write_text(json.dumps({"kind": "geo-lstm", "training": {"train_seeds": [101, 102],
                                                                                     "val_seeds": [150]}}))
    (tmp_path / "broken.json").write_text("{not json")
    assert training_seeds(tmp_path)["geo.json"] == {101, 102, 150}
    with pytest.raises(InputError, match=r"geo\.json"):
        check_seeds([102, 103], models_dir=tmp_path)
    warned = []
    lines = check_seeds([102, 103], allow_overlap=True, models_dir=tmp_path, warn=warned.append)
    assert lines == warned and "NOT held-out" in lines[0]
    assert check_seeds([103], models_dir=tmp_path) == []


def test_cli_refuses_training_seeds(tmp_path, capsys):
    from hrc_localizer.cli import main
    rc = main(["benchmark", "--suite", "drill-tasks", "--seeds", "1..3", "--out", str(tmp_path / "o"), "--quiet"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "training" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("argv", [["--seeds", "x"], ["--methods", "sgl,foo"], ["--methods", ""]])
def test_cli_bad_input(tmp_path, argv):
    from hrc_localizer.cli import main
    assert main(["benchmark", "--suite", "drill-tasks", "--out", str(tmp_path / "o"), "--quiet", *argv]) == 2
