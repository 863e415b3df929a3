"""windplan.files.atomic_path: a write that fails leaves the old file and no temporary file behind."""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import pytest

from windplan.files import atomic_path


def _listing(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_a_write_replaces_the_file_with_the_mode_open_would_give(tmp_path):
    target = tmp_path / "sub" / "result.json"  # the folder is made
    with atomic_path(target) as tmp:
        assert tmp.parent == target.parent and tmp.name.endswith(".tmp") and tmp.exists()
        tmp.write_text('{"a": 1}')
        assert not target.exists()  # nothing under the final name until the block ends
    assert target.read_text() == '{"a": 1}' and _listing(target.parent) == ["result.json"]
    plain = tmp_path / "plain.txt"
    with open(plain, "w") as fh:
        fh.write("x")
    assert (target.stat().st_mode & 0o777) == (plain.stat().st_mode & 0o777)


def test_a_failure_mid_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "log.npz"
    target.write_bytes(b"old content")
    with pytest.raises(OSError, match="disk full"), atomic_path(target) as tmp, open(tmp, "wb") as fh:
        fh.write(b"half of the new con")
        raise OSError("disk full")
    assert target.read_bytes() == b"old content" and _listing(tmp_path) == ["log.npz"]
    with pytest.raises(KeyboardInterrupt), atomic_path(tmp_path / "new.h5") as tmp:
        tmp.write_bytes(b"partial")
        raise KeyboardInterrupt
    assert _listing(tmp_path) == ["log.npz"]


def test_writers_of_the_same_file_never_share_a_temporary(tmp_path):
    target = tmp_path / "plan.json"
    seen: list[Path] = []
    barrier = threading.Barrier(4)

    def write(i: int) -> None:
        with atomic_path(target) as tmp:
            seen.append(tmp)
            barrier.wait(timeout=30)  # all four temporaries exist at once
            tmp.write_text(str(i))

    threads = [threading.Thread(target=write, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(set(seen)) == 4 and target.read_text() in {"0", "1", "2", "3"}
    assert _listing(tmp_path) == ["plan.json"]


def test_a_plan_and_a_flight_log_that_fail_to_write_keep_the_previous_file(tmp_path, monkeypatch):
    from windplan.flight import FlightLog, load_flight_log
    from windplan.planning import load_plan, plan_flight

    empty3 = np.zeros((2, 3))
    log = FlightLog(t=np.array([0.0, 0.01]), position=empty3, velocity=empty3,
                    attitude=np.tile([0.0, 0.0, 0.0, 1.0], (2, 1)), angular_velocity=empty3, target=empty3,
                    events=[], meta={"backend": "test"})
    path = tmp_path / "flight.npz"
    log.save(path)
    before = path.read_bytes()

    def broken_savez(fh, **arrays):
        fh.write(b"PK\x03\x04 half a zip")
        raise OSError("disk full")

    monkeypatch.setattr("windplan.flight.log.np.savez_compressed", broken_savez)
    with pytest.raises(OSError, match="disk full"):
        log.save(path)
    assert path.read_bytes() == before and load_flight_log(path).meta == {"backend": "test"}

    real_write_text = Path.write_text

    def broken_write_text(self, text, *args, **kwargs):
        real_write_text(self, text[: len(text) // 2], *args, **kwargs)
        raise OSError("disk full")

    occupancy = np.zeros((12, 8, 6), bool)
    occupancy[5:7, 2:6, :4] = True
    plan = plan_flight(np.ones(occupancy.shape), occupancy, (0.5, 0.5, 0.5), (5.5, 3.5, 0.5), dx=0.5,
                       origin=(0.0, 0.0, 0.0), clearance_m=0.1, v_max=0.5, a_max=1.0, poly4d_error_m=None)
    (tmp_path / "plan.json").write_text("the old plan")
    monkeypatch.setattr(Path, "write_text", broken_write_text)
    with pytest.raises(OSError, match="disk full"):
        plan.save_json(tmp_path / "plan.json")
    monkeypatch.undo()
    assert (tmp_path / "plan.json").read_text() == "the old plan"
    assert _listing(tmp_path) == ["flight.npz", "plan.json"]
    plan.save_json(tmp_path / "plan.json")
    assert load_plan(tmp_path / "plan.json").cells.tolist() == plan.cells.tolist()
