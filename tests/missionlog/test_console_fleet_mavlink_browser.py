"""The console flying a MAVLink fleet, in a real headless Chromium (Playwright, Debian's chromium as the other
console tests): two kinematic pymavlink vehicles on 127.0.0.1, a pilot override takes uas2 out; the page's Fleet
panel and map show both aircraft in their colours, uas2 ``out``, uas1 flown to the end."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from _mission_helpers import when
from test_console_browser import browser, open_console, scenario, shots  # noqa: F401 - the shared fixtures
from test_console_fleet_mavlink import console_of, kinematic, live_flags

from missionlog.live.vehicle.kinematic import COPTER_LOITER
from missionlog.readback.fleet import load_fleet, replay_fleet
from missionlog.views.fleet_colours import fleet_colour_hex

playwright_api = pytest.importorskip("playwright.sync_api")
expect = playwright_api.expect


def test_the_page_shows_each_flown_aircraft(open_console, tmp_path: Path) -> None:  # noqa: F811
    steps = 14
    with kinematic("north") as v1, kinematic("west") as v2:
        console = console_of(live_flags(tmp_path, {"uas1": v1.port, "uas2": v2.port}, steps))
        when(lambda: v2.setpoints >= 6, lambda: v2.pilot_mode(COPTER_LOITER))
        w = open_console(console)
        page = w.page
        expect(page.locator("#mode")).to_have_text("live", timeout=10000)
        items = page.locator("#fleet-list li")
        expect(items).to_have_count(2)
        expect(items.nth(1)).to_contain_text("uas2: sortie 1", timeout=20000)
        expect(items.nth(1)).to_contain_text(", out", timeout=20000)
        assert console.live.done.wait(60) and console.live.error is None
        expect(page.locator("#map0")).to_have_attribute("data-step", str(steps - 1), timeout=20000)
        expect(items.nth(0)).to_contain_text("uas1: sortie 1")
        expect(items.nth(0)).not_to_contain_text(", out")
        markers = page.locator("#map0 path.fleet-aircraft")
        expect(markers).to_have_count(2)
        assert [markers.nth(i).get_attribute("fill") for i in range(2)] == [fleet_colour_hex(0), fleet_colour_hex(1)]
        labels = page.locator("#map0 .fleet-label")
        expect(labels.nth(1)).to_contain_text(re.compile(r"uas2 · sortie 1 · battery \d+ · out"))
        w.assert_clean()
        w.server.stop()
    out = tmp_path / "console-fleet.mcap"
    assert [a.name for a in load_fleet(out).fleet.aircraft] == ["uas1", "uas2"]
    assert replay_fleet(out).integrity
