"""The campaign's result store: one CSV row per finished run, appended and flushed at once.

CSV (not Parquet) because a row must be on disk the moment its run finishes, and appending
to a CSV is atomic enough line by line; Parquet files cannot be appended to. Re-opening the
store reads the keys already there, so a re-run skips them (resumable). A partially written
last line (a crash mid-write) is dropped on reading and its run redone. An open store holds
the directory's lock (:mod:`.lock`): a second campaign into the same directory is refused
instead of writing every run twice.
"""
from __future__ import annotations

import csv
import json
import os
from pathlib import Path

from .lock import DirectoryLock
from .worker import ROW_FIELDS, row_key

__all__ = ["ResultStore"]


class ResultStore:
    """The rows of one campaign directory; ``with ResultStore(dir, spec) as store:`` locks it.

    The directory belongs to one campaign (its fingerprint, which leaves the number of runs out:
    a campaign may grow). ``rows`` are every row on disk, duplicates included (they are data);
    :meth:`rows_for` gives those of a spec's tasks.
    """

    def __init__(self, out_dir, spec):
        self.dir = Path(out_dir)
        if self.dir.exists() and not self.dir.is_dir():
            raise ValueError(f"the campaign directory {str(self.dir)!r} is an existing file")
        self.dir.mkdir(parents=True, exist_ok=True)
        self.path = self.dir / "runs.csv"
        self.meta = self.dir / "campaign.json"
        self.lock = DirectoryLock(self.dir).acquire()
        try:
            self.rows = self._read()
            self._claim(spec)
        except BaseException:
            self.lock.release()
            raise

    def _recorded(self) -> dict | None:
        """campaign.json, or None if missing or unreadable."""
        try:
            old = json.loads(self.meta.read_text())
        except (OSError, ValueError):
            return None
        return old if isinstance(old, dict) else None

    def _claim(self, spec) -> None:
        """Make the directory ``spec``'s, refusing one whose rows belong to another campaign."""
        fp = spec.fingerprint()
        old = self._recorded() or {}
        if self.rows and old.get("fingerprint") != fp:     # a directory without rows loses nothing
            held = f"another campaign (fingerprint {old['fingerprint']} != {fp})" if old.get("fingerprint") \
                else f"rows of an unknown campaign ({self.meta.name} missing or unreadable)"
            raise ValueError(f"--out {str(self.dir)!r} holds {held}; use a new directory")
        runs = spec.runs
        if old.get("fingerprint") == fp and isinstance(old.get("runs"), int):
            if old["runs"] >= runs:
                return
            runs = max(runs, old["runs"])
        tmp = self.meta.with_suffix(".json.tmp")
        tmp.write_text(json.dumps({"fingerprint": fp, "controllers": list(spec.controllers),
                                   "backends": list(spec.backends), "runs": runs,
                                   "seed": spec.seed, "t_final": spec.t_final}, indent=2))
        os.replace(tmp, self.meta)      # never a half-written campaign.json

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
        return {row_key(r) for r in self.rows}

    def rows_for(self, spec) -> list:
        """The rows of ``spec``'s tasks (a directory may hold more runs than ``spec.runs``)."""
        keys = {t.key for t in spec.tasks()}
        return [r for r in self.rows if row_key(r) in keys]

    def append(self, row: dict) -> None:
        new = not self.path.exists() or self.path.stat().st_size == 0
        with self.path.open("a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=ROW_FIELDS, extrasaction="ignore")
            if new:
                w.writeheader()
            w.writerow(row)
            f.flush()
        self.rows.append({k: "" if row.get(k) is None else str(row.get(k)) for k in ROW_FIELDS})

    def close(self) -> None:
        """Release the directory (the rows stay readable)."""
        self.lock.release()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
