"""The live Rerun view of a fleet (issue 29): ``live --aircraft K --rerun`` serves every aircraft's entities, the
same as the .rrd export's (read back with Rerun's own reader)."""

from __future__ import annotations

import socket
import threading

from test_live_viewers import _rrd

from missionlog.core.signals import StopFlag
from missionlog.live.fleet import fly_live_fleet
from missionlog.live.flight import LiveOptions
from missionlog.log import iter_mission
from missionlog.mission.fleet import identical_aircraft
from missionlog.readback.fleet import load_fleet
from missionlog.views.rerun_export import export_rrd

STEPS = 30


def _spec():
    from _mission_helpers import walker

    from missionlog.mission.spec import make_spec

    return make_spec(walker(), planner="fleet_greedy", start="north", rescuer=1, overrides={"max_steps": STEPS},
                     seed=2, mode="live", step_seconds=0.03, start_ns=1_700_000_000_000_000_000, ground_speed_m_s=5.0,
                     fleet=True)


def _fly(tmp_path) -> dict:
    s = _spec()
    urls: dict[str, str] = {}
    ready, box = threading.Event(), {}

    def on_ready(u: dict[str, str]) -> None:
        urls.update(u)
        ready.set()

    def run() -> None:
        try:
            box["result"] = fly_live_fleet(s, identical_aircraft(s, 2, endurance_min=2, swap_min=0.5),
                                           tmp_path / "f.mcap", LiveOptions(inputs="udp:127.0.0.1:0",
                                                                            rerun=("127.0.0.1", 0)),
                                           stop=StopFlag(), on_ready=on_ready)
        except BaseException as exc:  # noqa: BLE001 - surfaced by the test
            box["error"] = exc
            ready.set()

    th = threading.Thread(target=run, daemon=True)
    th.start()
    assert ready.wait(30) and "error" not in box, box.get("error")
    host, port = urls["rerun"].removeprefix("rerun+http://").removesuffix("/proxy").rsplit(":", 1)
    assert host == "127.0.0.1"
    with socket.create_connection((host, int(port)), timeout=5):
        pass  # the gRPC server is up on loopback while the fleet flies
    th.join(60)
    assert not th.is_alive() and "error" not in box, box.get("error")
    return box


def test_the_live_rerun_stream_of_a_fleet_has_every_aircraft_as_the_export(tmp_path) -> None:
    from missionlog.live.viewers.rerun_live import RerunLive

    box = _fly(tmp_path)
    result, _, _ = box["result"]
    assert result.steps == STEPS
    rec_path = tmp_path / "f.mcap"
    export_rrd(rec_path, tmp_path / "export.rrd")
    live = RerunLive("127.0.0.1", 0, also_save=str(tmp_path / "live.rrd"))
    last = None
    for env in iter_mission(rec_path):  # the messages as the live listener gets them, a step end after each step
        step = getattr(env.message, "step", None)
        if last is not None and step != last:
            live.on_step_end(last)
        live.on_message(env.topic, type(env.message), env.message.model_dump_json().encode(), env.log_time_ns)
        last = step if step is not None else last
    live.close()
    exported, streamed = _rrd(tmp_path / "export.rrd"), _rrd(tmp_path / "live.rrd")
    assert set(exported) == set(streamed)
    lf = load_fleet(rec_path)
    for a in lf.fleet.aircraft:
        flown = lf.flown_steps(a.name)
        assert len(flown) > 5
        for part in ("position", "path"):
            for root in ("map", "geo"):
                ent = f"/{root}/fleet/{a.name}/{part}"
                assert [r["step"] for r in streamed[ent] if "step" in r] == flown, ent
        for series in ("battery", "sortie"):
            def values(rows):
                return [r["Scalars:scalars"][0] for r in rows if r.get("Scalars:scalars")]
            ent = f"/series/fleet/{a.name}/{series}"
            assert values(streamed[ent]) == values(exported[ent]) and len(values(exported[ent])) == len(flown)
        path = [r for r in streamed[f"/map/fleet/{a.name}/path"] if "step" in r][-1]["LineStrips2D:strips"]
        exp = [r for r in exported[f"/map/fleet/{a.name}/path"] if "step" in r][-1]["LineStrips2D:strips"]
        assert path == exp and len(path) >= 2  # 2-minute batteries: more than one sortie in 30 steps
    for series in ("cumulative_reward", "found", "pos", "belief_entropy"):
        def values(rows):
            return [r["Scalars:scalars"][0] for r in rows if r.get("Scalars:scalars")]
        assert values(streamed[f"/series/{series}"]) == values(exported[f"/series/{series}"]), series
        assert len(values(exported[f"/series/{series}"])) == STEPS
