"""The fixed colour of each aircraft of a fleet, shared by the Rerun views and the console (issue 29).

Aircraft i of the fleet's order gets ``FLEET_PALETTE[i % 10]``: Okabe and Ito's colour-blind-safe
set without black (orange, sky blue, bluish green, yellow, blue, vermillion, reddish purple), then
white, grey and purple; none is the single aircraft's trajectory red nor the target's magenta.
"""

from __future__ import annotations

FLEET_PALETTE: tuple[tuple[int, int, int], ...] = (
    (230, 159, 0), (86, 180, 233), (0, 158, 115), (240, 228, 66), (0, 114, 178), (213, 94, 0), (204, 121, 167),
    (255, 255, 255), (153, 153, 153), (148, 103, 189),
)


def fleet_colour(index: int) -> tuple[int, int, int]:
    """The fixed colour of the aircraft at ``index`` in the fleet's order."""
    return FLEET_PALETTE[index % len(FLEET_PALETTE)]


def fleet_colour_hex(index: int) -> str:
    """The same colour as CSS ``#rrggbb``."""
    r, g, b = fleet_colour(index)
    return f"#{r:02x}{g:02x}{b:02x}"
