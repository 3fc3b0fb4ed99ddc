"""The campaign's result store: one CSV row per finished run, appended and flushed at once.

CSV (not Parquet) because a row must be on disk the moment its run finishes, and appending
to a CSV is atomic enough line by line; Parquet files cannot be appended to. Re-opening the
store reads the keys already there, so a re-run skips them (resumable). A partially written
last line (a crash mid-write) is dropped on reading and its run redone.
"""
from __future__ import annotations

import csv
import json
from pathlib import Path

from .worker import ROW_FIELDS

__all__ = ["ResultStore"]


class ResultStore:
    def __init__(self, out_dir, spec):
        self.dir = Path(out_dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.path = self.dir / "runs.csv"
        self.meta = self.dir / "campaign.json"
        fp = spec.fingerprint()
        if self.meta.exists():
            old = json.loads(self.meta.read_text())
            if old.get("fingerprint") != fp:
                raise ValueError(f"--out {str(self.dir)!r} holds another campaign (fingerprint "
                                 f"{old.get('fingerprint')} != {fp}); use a new directory")
        else:
            self.meta.write_text(json.dumps({"fingerprint": fp, "controllers": list(spec.controllers),
                                             "backends": list(spec.backends), "runs": spec.runs,
                                             "seed": spec.seed, "t_final": spec.t_final}, indent=2))
        self.rows = self._read()

    def _read(self) -> list:
        if not self.path.exists():
            return []
        rows = []
        with self.path.open(newline="") as f:
            for r in csv.DictReader(f):
                if None in r or any(r.get(k) is None for k in ROW_FIELDS):
                    continue              # a truncated last line: its run is redone
                rows.append(r)
        # rewrite without a torn line so appends start on a clean line
        if rows or self.path.stat().st_size:
            with self.path.open("w", newline="") as f:
                w = csv.DictWriter(f, fieldnames=ROW_FIELDS)
                w.writeheader()
                w.writerows(rows)
        return rows

    def done(self) -> set:
        return {(int(r["run"]), r["controller"], r["backend"]) for r in self.rows}

    def append(self, row: dict) -> None:
        new = not self.path.exists() or self.path.stat().st_size == 0
        with self.path.open("a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=ROW_FIELDS, extrasaction="ignore")
            if new:
                w.writeheader()
            w.writerow(row)
            f.flush()
        self.rows.append({k: "" if row.get(k) is None else str(row.get(k)) for k in ROW_FIELDS})
