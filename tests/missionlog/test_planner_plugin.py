"""A planner installed as a separate package (a ``missionlog.planners`` entry point) is in every verb.

The package is the complete example of docs/planner.md, read from the page, built and installed
with ``pip install --target`` into a temporary folder; the CLI runs in subprocesses with that
folder on PYTHONPATH (importlib.metadata finds the entry point there). No project file is edited
and the shared virtual environment is not modified.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from missionlog.log.reader import read_mission_start

ROOT = Path(__file__).resolve().parents[2]
NAME = "nearest"


def _doc_files() -> dict[str, str]:
    """The files of the plug-in example of docs/planner.md, by name."""
    text = (ROOT / "docs" / "planner.md").read_text(encoding="utf-8")
    blocks = re.findall(r"<!-- plugin-example: (\S+) -->\n```\w+\n(.*?)```", text, flags=re.S)
    return {name: body for name, body in blocks}


@pytest.fixture(scope="module")
def plugin_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The installed plug-in's folder (pip --target), built from the docs' two files."""
    files = _doc_files()
    assert set(files) == {"pyproject.toml", "missionlog_nearest.py"}
    src = tmp_path_factory.mktemp("plugin-src")
    for name, body in files.items():
        (src / name).write_text(body, encoding="utf-8")
    target = tmp_path_factory.mktemp("plugin-site")
    proc = subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-index", "--no-build-isolation",
         "--target", str(target), str(src)],
        capture_output=True, text=True, timeout=180,
    )
    assert proc.returncode == 0, proc.stderr
    assert any(p.name.startswith("missionlog_nearest-1.0.0") for p in target.iterdir())
    return target


def _cli(*args: str, plugin: Path | None, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    if plugin is not None:
        env["PYTHONPATH"] = str(plugin)
    return subprocess.run([sys.executable, "-m", "missionlog", *args], capture_output=True, text=True,
                          timeout=300, env=env, cwd=cwd)


def test_the_plugin_planner_is_in_evaluate_search(plugin_path: Path, tmp_path: Path,
                                                  capsys: pytest.CaptureFixture) -> None:
    args = ("evaluate", "search", "--planners", f"pomcp,{NAME}", "--rescuers", "1", "--starts", "north",
            "--runs-per-start", "2", "--max-steps", "40", "--set", "tree_queries=40", "--workers", "1",
            "--no-progress", "--json")
    proc = _cli(*args, "--reference", NAME, plugin=plugin_path, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    table = json.loads(proc.stdout)
    assert table["settings"]["planners"] == ["pomcp", NAME] and table["settings"]["reference"] == NAME
    row = table["rescuers"][0]
    assert row[NAME]["n_runs"] == 2 and 0.0 <= row[NAME]["localization_ratio"] <= 1.0
    assert set(row["comparisons"]) == {"pomcp"}  # every planner against the reference
    assert row["p_localization"] == row["comparisons"]["pomcp"]["p_localization"]
    assert set(table["timing"]) == {"pomcp", NAME}
    code = "from planner.registry import planner_version; print(planner_version('nearest'))"
    env = {**os.environ, "PYTHONPATH": str(plugin_path)}
    version = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=60)
    assert version.stdout.strip() == "missionlog-nearest 1.0.0", version.stderr
    # without the package on the path (this process) the name is unknown: exit 2, one line naming the flag
    from missionlog.cli import main

    assert main(list(args)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"--planners: unknown planner '{NAME}'" in err


def test_the_plugin_planner_flies_records_and_replays(plugin_path: Path, tmp_path: Path) -> None:
    out = tmp_path / "n.mcap"
    args = ("simulate", "--rescuer", "1", "--start", "north", "--planner", NAME, "--seed", "3",
            "--set", f"plugins.{NAME}.radius=1", "--set", "max_steps=60", "--json")
    proc = _cli(*args, "-o", str(out), plugin=plugin_path, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["steps"] >= 1
    start = read_mission_start(out)  # a second reader: the recording names the plug-in and its settings
    assert start.planner == NAME and start.planner_config["plugins"] == {NAME: {"radius": 1}}
    again = tmp_path / "again.mcap"
    assert _cli(*args, "-o", str(again), plugin=plugin_path, cwd=tmp_path).returncode == 0
    assert out.read_bytes() == again.read_bytes()  # same seed, same recording
    replay = _cli("replay", str(out), plugin=plugin_path, cwd=tmp_path)
    assert replay.returncode == 0, replay.stdout + replay.stderr
    # the plug-in's own validation: exit 2, one line naming its setting
    bad = _cli(*args[:-1], "--set", f"plugins.{NAME}.radius=-1", "-o", str(tmp_path / "bad.mcap"),
               plugin=plugin_path, cwd=tmp_path)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and f"plugins.{NAME}.radius" in bad.stderr
    assert not (tmp_path / "bad.mcap").exists()


def test_unknown_planner_names_exit_2_with_one_line(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from missionlog.cli import main

    for args in (["simulate", "--rescuer", "1", "--start", "north", "--planner", "astar", "-o", str(tmp_path / "x.mcap")],
                 ["evaluate", "search", "--runs-per-start", "1", "--planners", "pomcp,astar"],
                 ["evaluate", "search", "--runs-per-start", "1", "--planners", "pomcp,greedy", "--reference", "astar"],
                 ["evaluate", "search", "--runs-per-start", "1", "--planners", "pomcp,greedy",
                  "--reference", "lawnmower"]):
        assert main(args) == 2, args
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and ("astar" in err or "--reference: 'lawnmower'" in err), err
    assert not list(tmp_path.iterdir())
