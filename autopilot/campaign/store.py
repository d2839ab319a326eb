"""A campaign's results folder: rows streamed to a journal as they finish, and the table built from it.

``rows.jsonl`` holds one JSON record per finished row, appended, flushed and fsync'd as each row
comes back, so a campaign killed at any moment keeps every row it had finished; a line cut short by
the kill is dropped (and counted) when the journal is read again.  ``results.parquet`` (pyarrow;
``results.csv`` without it) is the whole table, rewritten from the journal at the end of each
sweep.  ``campaign.json`` names the campaign the folder belongs to.
"""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path
from typing import Any, TextIO

JOURNAL = "rows.jsonl"


class ResultStore:
    def __init__(self, out: Path) -> None:
        self.out = out
        self.journal = out / JOURNAL
        self.dropped_lines = 0  # torn or garbled lines skipped by ``load``
        self._fh: TextIO | None = None

    def load(self) -> dict[int, dict[str, Any]]:
        """The finished rows by row id (the last record of a row wins)."""
        rows: dict[int, dict[str, Any]] = {}
        self.dropped_lines = 0
        if not self.journal.is_file():
            return rows
        with self.journal.open(encoding="utf-8", errors="replace") as fh:
            for line in fh:
                try:
                    rec = json.loads(line)
                    rows[int(rec["row"])] = rec
                except (ValueError, KeyError, TypeError):
                    self.dropped_lines += 1
        return rows

    def open(self, meta: dict[str, Any]) -> None:
        self.out.mkdir(parents=True, exist_ok=True)
        (self.out / "campaign.json").write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
        self._repair()
        self._fh = self.journal.open("a", encoding="utf-8")

    def _repair(self) -> None:
        """End a journal whose last line was cut short with a newline, so the next record starts clean."""
        if self.journal.is_file() and self.journal.stat().st_size:
            with self.journal.open("rb+") as fh:
                fh.seek(-1, os.SEEK_END)
                if fh.read(1) != b"\n":
                    fh.write(b"\n")

    def append(self, record: dict[str, Any]) -> None:
        if self._fh is None:
            raise RuntimeError("ResultStore.append before open")
        self._fh.write(json.dumps(record) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def write_table(self, records: list[dict[str, Any]]) -> Path:
        """The table of ``records`` (sorted by row) as Parquet, or CSV without pyarrow."""
        records = sorted(records, key=lambda r: r["row"])
        columns = list(dict.fromkeys(k for r in records for k in r))
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            path = self.out / "results.csv"
            with path.open("w", newline="", encoding="utf-8") as fh:
                w = csv.DictWriter(fh, columns)
                w.writeheader()
                w.writerows(records)
            return path
        path = self.out / "results.parquet"
        table = pa.Table.from_pylist([{c: r.get(c) for c in columns} for r in records])
        pq.write_table(table, path)
        return path
