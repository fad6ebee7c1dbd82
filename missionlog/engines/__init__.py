"""Engines that run many independent jobs (episodes, recordings) in batches: ``local`` and ``ray``.

An engine maps an item function over batches of items with one shared payload (maps, settings)
shipped to each worker once. ``open_engine("local" | "ray", ...)`` gives one; results come back
in completion order and callers sort them, so nothing depends on the engine. docs/search.md.
"""

from __future__ import annotations

from missionlog.engines.base import (
    ENGINE_NAMES,
    Batch,
    BatchResult,
    Engine,
    ItemFn,
    ItemResult,
    make_batches,
    open_engine,
)

__all__ = [
    "ENGINE_NAMES",
    "Batch",
    "BatchResult",
    "Engine",
    "ItemFn",
    "ItemResult",
    "make_batches",
    "open_engine",
]
