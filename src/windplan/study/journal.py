"""The study's resumable journal: ``study.json`` (its settings) and ``missions.jsonl`` (one line per mission).

Every finished mission is appended to ``missions.jsonl`` at once, flushed to disk, so a study
killed mid-way resumes where it stopped (a torn last line is dropped and that mission flown
again: none is lost or counted twice). A mission's record is ``{"scene", "mission", "start",
"goal", "seeds", "plans"}``; each plan holds its ``length_m`` and one :func:`flight_record` per
seed, or the ``error`` the planner refused it with.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from windplan.files import atomic_path
from windplan.flight.log import FlightLog
from windplan.study.errors import StudyError

STUDY_FORMAT = "windplan.flight-study"
#: The scores kept per flight (:func:`windplan.flight.score.score_flight`).
SCORES = ("mean_displacement_m", "mean_angular_velocity_rad_s", "accumulated_challenge", "contacts", "duration_s",
          "completed")


def flight_record(score: dict[str, Any], log: FlightLog, seed: int) -> dict[str, Any]:
    """One flight in the journal: its :data:`SCORES`, its seed and the fail-safe that ended it (None: none did)."""
    return {k: score[k] for k in SCORES} | {"seed": int(seed), "fail_safe": log.meta.get("failsafe")}


def read_records(path: Path) -> list[dict[str, Any]]:
    """The finished missions of ``missions.jsonl``; a torn last line (a killed study) is dropped from the file."""
    if not path.exists():
        return []
    text = path.read_text()
    lines = text.split("\n")
    records, good = [], 0
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            if any(rest.strip() for rest in lines[i + 1:]):
                raise StudyError(f"{path} line {i + 1} is corrupt (not the torn end of a killed study): "
                                 f"move the file away to start again") from None
            break
        good += len(line) + 1
    if good < len(text.rstrip("\n")) + 1 and len(text) > good:
        with open(path, "r+", encoding="utf-8") as fh:
            fh.truncate(good)
    return records


def append_record(path: Path, record: dict[str, Any]) -> None:
    """Append one finished mission as a line, flushed to disk before the next starts."""
    with open(path, "a", encoding="utf-8") as fh:
        fh.write(json.dumps(record) + "\n")
        fh.flush()
        os.fsync(fh.fileno())


def check_header(out: Path, header: dict[str, Any]) -> None:
    """Write ``study.json`` for a new study; refuse to resume one made with other settings."""
    path = out / "study.json"
    if path.exists():
        old = json.loads(path.read_text())
        if old != header:
            differ = sorted(k for k in set(old) | set(header) if old.get(k) != header.get(k))
            raise StudyError(f"{out} holds a study with other settings (differs in {differ}): pass another --out "
                             f"or the same settings to resume it")
        return
    out.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        Path(tmp).write_text(json.dumps(header, indent=1))
