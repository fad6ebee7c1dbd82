"""The default Rerun layout of an exported mission: map views, time series and text log.

One column per recording (two side by side with ``--compare``). A column holds tabs of 2D
map views (belief with the flown trajectory, reward mean, reward variance, the geographic
layers) and a geographic map view (lon/lat), then the time series and the text log. The
entity paths follow :mod:`missionlog.views.rerun_export`.
"""

from __future__ import annotations

from collections.abc import Sequence

import rerun.blueprint as rrb

# Sub-trees of a mission's entity root (see rerun_export's module docstring).
MAP = "map"
GEO = "geo"
SERIES = "series"
TIMING = "timing"
LOG = "log"

# Overlays drawn on top of every 2D map view.
_OVERLAYS = ("outline", "start", "target", "sketches", "waypoints", "trajectory", "uas", "fleet")


def entity(root: str, *parts: str) -> str:
    """The entity path ``root/part/...`` (``root`` "" or "/name")."""
    return "/".join([root.rstrip("/"), *parts]) if root.strip("/") else "/" + "/".join(parts)


def _map_view(root: str, name: str, base: Sequence[str]) -> rrb.Spatial2DView:
    """A 2D view of ``root``/map showing the ``base`` image entities and every overlay."""
    origin = entity(root, MAP)
    contents = [f"$origin/{b}/**" for b in base] + [f"$origin/{o}/**" for o in _OVERLAYS]
    return rrb.Spatial2DView(origin=origin, contents=contents, name=name)


def mission_column(root: str, title: str, layer_names: Sequence[str] = (), *, timing: bool = True) -> rrb.Vertical:
    """The views of one recording whose entities live under ``root`` (the timing view only when
    the recording has wall-clock timings: an empty view explains nothing)."""
    tabs: list[rrb.View] = [
        _map_view(root, f"{title}: belief", ["belief"]),
        _map_view(root, f"{title}: reward mean", ["reward/mean"]),
        _map_view(root, f"{title}: reward variance", ["reward/var"]),
    ]
    tabs += [_map_view(root, f"{title}: layer {layer}", [f"layers/{layer}"]) for layer in layer_names]
    tabs.append(rrb.MapView(origin=entity(root, GEO), name=f"{title}: map", zoom=13.0))
    bottom: list[rrb.View] = [rrb.TextLogView(origin=entity(root, LOG), name=f"{title}: log")]
    if timing:
        bottom.append(rrb.TimeSeriesView(origin=entity(root, TIMING), name=f"{title}: timing (ms)"))
    return rrb.Vertical(
        rrb.Tabs(*tabs, active_tab=0),
        rrb.TimeSeriesView(origin=entity(root, SERIES), name=f"{title}: time series"),
        rrb.Tabs(*bottom),
        row_shares=[3, 2, 2],
    )


def mission_blueprint(columns: Sequence[tuple[str, str, Sequence[str]]],
                      timing: Sequence[bool] | None = None) -> rrb.Blueprint:
    """The default blueprint: one column per ``(root, title, layer_names)``, side by side;
    ``timing[i]`` says whether recording i has timings (default: all)."""
    if not columns:
        raise ValueError("columns: at least one recording is needed")
    flags = list(timing) if timing is not None else [True] * len(columns)
    cols = [mission_column(root, title, layers, timing=t) for (root, title, layers), t in zip(columns, flags, strict=True)]
    return rrb.Blueprint(
        rrb.Horizontal(*cols),
        rrb.TimePanel(state="expanded"),
        rrb.SelectionPanel(state="collapsed"),
        collapse_panels=False,
    )
