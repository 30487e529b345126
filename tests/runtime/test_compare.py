"""`compare_recordings`: message by message (topic, log time, publish time, payload bytes), metadata
ignored, a topic filter, a missing message, a truncated file, bad paths; the module's command line."""
from __future__ import annotations

import pytest

from hrc_localizer.errors import InputError
from hrc_localizer.runtime.compare import compare_recordings, main
from hrc_localizer.runtime.recording import Recorder

SCALE = b'{"t_ns":%d,"scale":1.0,"reason":"clear"}'
TRUTH = b'{"t_ns":%d,"p_m":[0.0,0.0,1.0]}'


def _record(path, metadata=None, *, change=None, skip=None, n=50):
    """n ticks of /safety/scale and /truth/hand; `change(topic, i, data)` may alter a payload, `skip(topic,
    i)` leave a message out."""
    with Recorder(path, metadata or {"session": {"host": "a"}}) as w:
        for i in range(n):
            for topic, fmt in (("/safety/scale", SCALE), ("/truth/hand", TRUTH)):
                data = fmt % i
                if change is not None:
                    data = change(topic, i, data)
                if skip is None or not skip(topic, i):
                    w.write(topic, i * 1_000_000, i * 1_000_000, data)
    return path


def test_identical_runs_compare_identical_whatever_their_metadata(tmp_path):
    a = _record(tmp_path / "a.mcap", {"session": {"host": "a", "utc_opened": "then"}})
    b = _record(tmp_path / "b.mcap", {"session": {"host": "b", "utc_opened": "now"}})
    diff = compare_recordings(a, b)
    assert diff.identical and diff.compared == 100 and not diff.different
    assert main([str(a), str(b)]) == 0


def test_a_changed_payload_is_found_and_shown(tmp_path, capsys):
    a = _record(tmp_path / "a.mcap")
    b = _record(tmp_path / "b.mcap", change=lambda topic, i, data: data.replace(b"1.0,", b"0.5,")
                if topic == "/safety/scale" and i == 7 else data)
    diff = compare_recordings(a, b)
    assert not diff.identical and diff.different == {"/safety/scale": 1}
    assert "message 15:" in diff.examples[0] and b'"scale":0.5'.decode() in diff.examples[0]
    assert compare_recordings(a, b, topics=["/truth/hand"]).identical  # the filter leaves the change out
    assert main([str(a), str(b)]) == 1
    assert "1 different" in capsys.readouterr().out


def test_a_missing_message_shifts_the_rest_and_counts_the_surplus(tmp_path):
    a = _record(tmp_path / "a.mcap")
    b = _record(tmp_path / "b.mcap", skip=lambda topic, i: topic == "/truth/hand" and i == 49)
    diff = compare_recordings(a, b)
    assert diff.compared == 100 and diff.different == {"/truth/hand": 1} and "(no message)" in diff.examples[0]


def test_a_truncated_recording_is_never_identical(tmp_path):
    a = _record(tmp_path / "a.mcap")
    cut = tmp_path / "cut.mcap"
    data = a.read_bytes()
    cut.write_bytes(data[: len(data) - 40])  # the footer and the end of the summary are gone
    diff = compare_recordings(a, cut)
    assert not diff.identical and diff.unread and "cut.mcap" in diff.unread[0]


def test_bad_paths_and_command_lines(tmp_path, capsys):
    a = _record(tmp_path / "a.mcap")
    with pytest.raises(InputError, match="no such recording"):
        compare_recordings(a, tmp_path / "absent.mcap")
    assert main([str(a), str(tmp_path / "absent.mcap")]) == 2
    assert "absent.mcap: no such recording" in capsys.readouterr().err
    assert main([str(a)]) == 2
