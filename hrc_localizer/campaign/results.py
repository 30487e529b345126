"""The campaign's per-run results: one JSON object per line in DIR/runs.jsonl, appended (and flushed) as
each run ends, so an interrupted campaign keeps every finished run and resumes with the rest."""
from __future__ import annotations

import json
from pathlib import Path

RESULTS_FILE = "runs.jsonl"


class ResultStore:
    def __init__(self, directory: str | Path, read_only: bool = False) -> None:
        """`read_only`: only read (a campaign may be appending to the file meanwhile: its last line may be
        half written, and is skipped, not cut)."""
        self.path = Path(directory) / RESULTS_FILE
        if not read_only:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._drop_cut_line()

    def _drop_cut_line(self) -> None:
        """A line cut by an interruption (no newline at the end) is removed, so the next run's line does
        not continue it."""
        if not self.path.exists():
            return
        data = self.path.read_bytes()
        if data and not data.endswith(b"\n"):
            self.path.write_bytes(data[: data.rfind(b"\n") + 1])

    def load(self) -> list[dict]:
        """Every complete result line (a line cut by an interruption is skipped)."""
        if not self.path.exists():
            return []
        rows = []
        for line in self.path.read_text(encoding="utf-8").splitlines():
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:
                continue
        return rows

    def finished(self) -> list[dict]:
        """One row per finished run (the last one stored), in run-id order."""
        rows = {r["run_id"]: r for r in self.load() if "error" not in r}
        return [rows[k] for k in sorted(rows)]

    def failures(self) -> list[dict]:
        """Runs whose last stored row is an error."""
        last = {r["run_id"]: r for r in self.load()}
        return [r for _k, r in sorted(last.items()) if "error" in r]

    def done_ids(self) -> set[str]:
        """The runs that finished (a run stored with an error is run again)."""
        return {r["run_id"] for r in self.load() if "error" not in r}

    def append(self, row: dict) -> None:
        with self.path.open("a", encoding="utf-8") as f:
            f.write(json.dumps(row, sort_keys=True) + "\n")
            f.flush()
