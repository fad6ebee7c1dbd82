"""The console's fleet in a real headless Chromium (Playwright, Debian's chromium as the other console tests):
the replay of a fleet recording shows every aircraft (name, colour, sortie, battery) on the map and in the side
panel; the page flies a simulated fleet (aircraft K) and follows it. docs/img/console-fleet.png is taken here."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from _mission_helpers import SORTIE_FLEET, fleet_recording
from test_console_browser import browser, open_console, scenario, shots  # noqa: F401 - the shared fixtures

from missionlog.console.session import Console, ConsoleConfig
from missionlog.readback.fleet import load_fleet
from missionlog.views.fleet_colours import fleet_colour_hex

playwright_api = pytest.importorskip("playwright.sync_api")
expect = playwright_api.expect

FLEET = SORTIE_FLEET
AT = 24  # the replay step checked and shown


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return fleet_recording(tmp_path_factory.mktemp("fleet"))


def _expected(lf, k: int) -> list[tuple[str, int, int, list[int]]]:
    """(name, sortie, battery, cell) of every aircraft after step k, from the recording (load_fleet)."""
    out = []
    for a in lf.fleet.aircraft:
        last = [m for t in sorted(lf.aircraft) if t <= k for m in lf.aircraft[t] if m.aircraft == a.name][-1]
        events = [e for t in sorted(lf.sorties) if t <= k for e in lf.sorties[t] if e.aircraft == a.name]
        battery = events[-1].battery if events and events[-1].step == k else last.battery
        out.append((a.name, last.sortie, battery, [last.robot_row, last.robot_col]))
    return out


def test_replay_of_a_fleet_shows_every_aircraft(open_console, scenario, recording, shots):  # noqa: F811
    lf = load_fleet(recording)
    console = Console(ConsoleConfig(scenario=scenario, recordings=[recording]))
    w = open_console(console)
    page, map0 = w.page, w.page.locator("#map0")
    expect(map0).to_have_attribute("data-replay-step", "0")
    page.locator("#slider").focus()
    for _ in range(AT):
        page.keyboard.press("ArrowRight")
    expect(map0).to_have_attribute("data-replay-step", str(AT))
    want = _expected(lf, AT)
    expect(map0).to_have_attribute("data-fleet", " ".join(f"{n}:{s}:{b}:{c[0]},{c[1]}" for n, s, b, c in want))
    items = page.locator("#fleet-list li")
    expect(items).to_have_count(2)
    for i, (name, sortie, battery, _) in enumerate(want):
        expect(items.nth(i)).to_contain_text(f"{name}: sortie {sortie}, battery {battery}")
        colour = items.nth(i).locator(".swatch").evaluate("e => getComputedStyle(e).backgroundColor")
        r, g, b = (int(x) for x in re.findall(r"\d+", colour)[:3])
        assert f"#{r:02x}{g:02x}{b:02x}" == fleet_colour_hex(i)
    # on the map: one marker and one path an aircraft, in its colour, labelled with its name, sortie and battery
    markers = page.locator("#map0 path.fleet-aircraft")
    expect(markers).to_have_count(2)
    assert [markers.nth(i).get_attribute("fill") for i in range(2)] == [fleet_colour_hex(0), fleet_colour_hex(1)]
    paths = page.locator("#map0 path.fleet-path")
    expect(paths).to_have_count(2)
    assert [paths.nth(i).get_attribute("stroke") for i in range(2)] == [fleet_colour_hex(0), fleet_colour_hex(1)]
    labels = page.locator("#map0 .fleet-label")
    for i, (name, sortie, battery, _) in enumerate(want):
        expect(labels.nth(i)).to_contain_text(f"{name} · sortie {sortie} · battery {battery}")
    expect(page.locator("#step")).to_have_text(str(AT))
    page.screenshot(path=str(shots / "console-fleet.png"))
    assert (shots / "console-fleet.png").stat().st_size > 10_000
    w.assert_clean()


def test_the_page_flies_a_simulated_fleet(open_console, scenario, tmp_path):  # noqa: F811
    console = Console(ConsoleConfig(scenario=scenario, rescuer=1, record_dir=tmp_path))
    w = open_console(console)
    page = w.page
    page.select_option("#fly-planner", "greedy")
    page.select_option("#fly-start", "north")
    page.fill("#fly-step", "0.1")
    page.fill("#fly-aircraft", "2")
    page.fill("#fly-endurance", "2")
    page.fill("#fly-swap", "0.5")
    page.click("#fly")
    expect(page.locator("#mode")).to_have_text("live", timeout=10000)
    expect(page.locator("#map0")).to_have_attribute("data-step", re.compile(r"^([6-9]|\d\d+)$"), timeout=15000)
    items = page.locator("#fleet-list li")
    expect(items).to_have_count(2)
    expect(items.nth(0)).to_contain_text("uas1: sortie")
    expect(items.nth(1)).to_contain_text("uas2: sortie")
    expect(page.locator("#map0 path.fleet-aircraft")).to_have_count(2)
    w.assert_clean()
    w.server.stop()
    console.close()
    (out,) = tmp_path.glob("console-*-greedy.mcap")
    lf = load_fleet(out)
    assert [a.name for a in lf.fleet.aircraft] == ["uas1", "uas2"] and lf.n_steps >= 6
