"""The one error type for bad user input: it names the file and, where known, the line and the column
or key, so the CLI can print it as a single line such as
`log.csv:6: column 'range_B': 'abc' is not a number`."""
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
