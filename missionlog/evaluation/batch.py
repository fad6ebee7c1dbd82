"""Replay or re-plan many recordings on an engine (``missionlog batch replay|replan``).

Recordings are a folder's ``*.mcap`` files (sorted) or the files a glob matches. Each is one
item of the engine (``missionlog.evaluation.executors``): a bad recording becomes that item's error and the
others go on. Results are returned in the recordings' order whatever engine ran them. With
``--engine ray`` on several machines the recordings and OUTDIR must be on a shared file system
(workers open the paths they are given).
"""

from __future__ import annotations

import glob
from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from missionlog.core.errors import InputError
from missionlog.core.progress import progress_bar
from missionlog.evaluation.executors import BatchExecutor, make_batches
from missionlog.evaluation.executors.base import Shared


def find_recordings(spec: str) -> list[Path]:
    """The recordings of ``DIR`` (its ``*.mcap``, sorted) or of a glob; InputError if none."""
    path = Path(spec)
    if path.is_dir():
        found = sorted(p for p in path.glob("*.mcap") if p.is_file())
    elif glob.has_magic(spec):
        found = sorted(Path(p) for p in glob.glob(spec, recursive=True) if Path(p).is_file())
    elif path.is_file():
        found = [path]
    else:
        raise InputError(f"recordings: {spec!r} is neither a folder, a file nor a glob that matches")
    if not found:
        raise InputError(f"recordings: no .mcap recording in {spec!r}")
    return found


def replan_outputs(sources: Sequence[Path], outdir: str | Path) -> list[Path]:
    """OUTDIR/<name of each source>; InputError when two sources share a name or one would be overwritten."""
    out = Path(outdir)
    if out.exists() and not out.is_dir():
        raise InputError(f"-o: {str(out)!r} exists and is not a folder")
    targets = [out / s.name for s in sources]
    seen: dict[Path, Path] = {}
    for src, dst in zip(sources, targets, strict=True):
        if dst in seen:
            raise InputError(f"-o: {src} and {seen[dst]} would both be written to {dst}")
        seen[dst] = src
        if dst.exists() and dst.resolve() in {s.resolve() for s in sources}:
            raise InputError(f"-o: {dst} is one of the source recordings; choose another folder")
        if dst.exists():
            raise InputError(f"-o: {dst} exists; nothing is overwritten (remove it or choose another folder)")
    return targets


def _replay_item(shared: Mapping[str, Any], cache: dict, key: Hashable, item: str) -> dict[str, Any]:
    """Worker side: replay one recording, its JSON report."""
    from missionlog.readback.fleet import is_fleet, replay_fleet
    from missionlog.readback.reader import Recording
    from missionlog.readback.replay import replay

    if is_fleet(Recording(item).start):  # a fleet's steps are replayed by the fleet engine
        return replay_fleet(item, scenario=shared.get("scenario")).to_json()
    return replay(item, scenario=shared.get("scenario")).to_json()


def _replan_item(shared: Mapping[str, Any], cache: dict, key: Hashable, item: tuple[str, str]) -> dict[str, Any]:
    """Worker side: re-plan one recording into its output, the JSON report."""
    from missionlog.readback.replan import replan

    src, dst = item
    Path(dst).parent.mkdir(parents=True, exist_ok=True)
    return replan(src, dst, planner=shared["planner"], preset=shared.get("preset"),
                  overrides=shared.get("overrides"), scenario=shared.get("scenario")).to_json()


@dataclass(frozen=True)
class BatchItem:
    """One recording's result: ``report`` (the verb's JSON) or ``error``."""

    recording: str
    report: dict[str, Any] | None = None
    error: str = ""

    @property
    def ok(self) -> bool:
        return self.report is not None


def run_batch_verb(kind: str, engine: BatchExecutor, items: Sequence[Any], options: Mapping[str, Any], *,
                   progress: bool = False) -> list[BatchItem]:
    """Run ``kind`` ("replay" or "replan") over ``items`` on ``engine``; results in the items' order."""
    fn = {"replay": _replay_item, "replan": _replan_item}[kind]
    batches = make_batches([(kind, list(items))], 1)  # a recording is seconds of work: one per task
    by_item: dict[Any, BatchItem] = {}
    with progress_bar(len(items), unit="recordings", desc=kind, enabled=progress) as bar:
        for batch in engine.run(fn, Shared(dict(options)), batches):
            for res in batch.results:
                name = res.item if isinstance(res.item, str) else res.item[0]
                key = res.item if isinstance(res.item, str) else tuple(res.item)
                by_item[key] = BatchItem(name, res.value) if res.ok else BatchItem(name, error=res.error)
            bar.update(len(batch.results))
    return [by_item[it if isinstance(it, str) else tuple(it)] for it in items]
