"""The recording's background fsync (missionlog/log/_sync.py): real fsyncs during the mission on the
recording's own fd, coalesced and rate-limited, joined before the final fsync and the close, and an
error of one raised by finish with the file named, never lost."""

from __future__ import annotations

import errno
import os
import threading
import time
from pathlib import Path

import pytest

import missionlog.log._sync as sync_mod
from missionlog.log import MissionWriter, iter_mission, topics
from missionlog.log._sync import BackgroundSync
from missionlog.log.schemas import PlannerStep
from missionlog.log.synthetic import synthetic_start


def _step(s: int) -> PlannerStep:
    return PlannerStep(step=s, map_revision=0, robot_row=0, robot_col=0, battery=10, action=4, plan_seed=s)


def _threads() -> list[str]:
    return [t.name for t in threading.enumerate() if t.name == "missionlog-fsync"]


def _counting(monkeypatch: pytest.MonkeyPatch) -> list[tuple[int, int]]:
    """Each background fsync as (fd, file size at that moment): the real call is made."""
    seen: list[tuple[int, int]] = []
    real = os.fsync

    def fsync(fd: int) -> None:
        seen.append((fd, os.fstat(fd).st_size))
        real(fd)

    monkeypatch.setattr(sync_mod.os, "fsync", fsync)
    return seen


def test_steps_are_synced_during_the_mission_and_the_thread_is_joined(tmp_path: Path,
                                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    seen = _counting(monkeypatch)
    log = MissionWriter(tmp_path / "m.mcap")
    log.start(synthetic_start())
    assert _threads() == ["missionlog-fsync"]
    fd = log._stream.fileno()
    for s in range(6):
        log.write(topics.PLANNER_STEP, _step(s), step=s)
        log.flush_step()
        time.sleep(0.05)  # longer than the 20 ms interval: each step gets its own sync
    assert len(seen) >= 5 and {f for f, _ in seen} == {fd}
    sizes = [n for _, n in seen]
    assert sizes == sorted(sizes) and sizes[-1] == os.fstat(fd).st_size  # the last step was synced too
    log.finish()
    assert _threads() == []
    assert [e.message.step for e in iter_mission(tmp_path / "m.mcap") if e.topic == topics.PLANNER_STEP] == list(range(6))


def test_kicks_coalesce_and_are_rate_limited(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    seen = _counting(monkeypatch)
    fd = os.open(tmp_path / "f", os.O_WRONLY | os.O_CREAT, 0o644)
    try:
        s = BackgroundSync(fd, interval_s=0.1)
        t0 = time.monotonic()
        while time.monotonic() - t0 < 0.35:
            os.write(fd, b"x" * 100)
            s.kick()
            time.sleep(0.001)
        s.close()
        assert 2 <= len(seen) <= 5  # ~300 kicks, one sync per 0.1 s at most
        s.close()  # twice: harmless
    finally:
        os.close(fd)


def test_close_does_not_wait_out_the_interval(tmp_path: Path) -> None:
    fd = os.open(tmp_path / "f", os.O_WRONLY | os.O_CREAT, 0o644)
    try:
        s = BackgroundSync(fd, interval_s=30.0)
        s.kick()
        time.sleep(0.05)
        t0 = time.monotonic()
        s.close()
        assert time.monotonic() - t0 < 1.0
    finally:
        os.close(fd)


def test_an_error_of_a_background_sync_is_raised_by_finish(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def failing(fd: int) -> None:
        raise OSError(errno.EIO, "Input/output error")

    monkeypatch.setattr(sync_mod.os, "fsync", failing)
    path = tmp_path / "m.mcap"
    with pytest.raises(OSError, match="Input/output error") as err, MissionWriter(path) as log:
        log.start(synthetic_start())
        log.write(topics.PLANNER_STEP, _step(0), step=0)
        log.flush_step()
        time.sleep(0.1)
    assert err.value.errno == errno.EIO and err.value.filename == str(log.part_path)
    assert not path.exists() and log.part_path.exists()  # never renamed: recover it
    assert _threads() == []


def test_abort_joins_the_thread_and_keeps_the_part(tmp_path: Path) -> None:
    with pytest.raises(RuntimeError, match="boom"), MissionWriter(tmp_path / "m.mcap") as log:
        log.start(synthetic_start())
        log.write(topics.PLANNER_STEP, _step(0), step=0)
        log.flush_step()
        raise RuntimeError("boom")
    assert _threads() == [] and log.part_path.exists()


def test_fsync_every_step_needs_no_thread(tmp_path: Path) -> None:
    log = MissionWriter(tmp_path / "m.mcap", fsync=True)
    log.start(synthetic_start())
    assert _threads() == []
    log.finish()
    off = MissionWriter(tmp_path / "n.mcap", background_sync=False)
    off.start(synthetic_start())
    assert _threads() == []
    off.finish()
