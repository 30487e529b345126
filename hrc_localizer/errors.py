"""The one error type for bad user input: it names the file and, where known, the line and the column
or key, so the CLI can print it as a single line such as
`log.csv:6: column 'range_B': 'abc' is not a number`. `read_text_file` reads a text input file with
those errors."""
from __future__ import annotations


class InputError(Exception):
    """Bad input (a file, a flag, a recording). `str()` is a complete one-line message."""

    def __init__(self, problem: str, *, file: object | None = None, line: int | None = None,
                 column: str | None = None, key: str | None = None) -> None:
        self.problem, self.line, self.column, self.key = problem, line, column, key
        self.file = None if file is None else str(file)
        where = (self.file or "") + (f":{line}" if line is not None else "")
        parts = [where] if where else []
        if column:
            parts.append(f"column '{column}'")
        if key:
            parts.append(f"key '{key}'")
        super().__init__(": ".join(parts + [problem]))


class RecordingError(RuntimeError):
    """A recording's writer process failed or did not finish (the message says why): a full disk, a lost
    drive. The CLI reports it as such (exit 5), not as an internal error."""


def read_text_file(path, what: str) -> str:
    """The text of a UTF-8 file (a byte-order mark skipped); `InputError` naming the file when it is
    missing, a directory or not UTF-8. `what` names the kind of file in the message ("points file")."""
    from pathlib import Path
    path = Path(path)
    try:
        return path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise InputError(f"no such {what}", file=path) from None
    except IsADirectoryError:
        raise InputError(f"is a directory, not a {what}", file=path) from None
    except UnicodeDecodeError:
        raise InputError("not a UTF-8 text file", file=path) from None
