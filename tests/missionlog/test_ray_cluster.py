"""``--engine ray`` on a real two-node Ray cluster (started here, 1 CPU per node): same table as local.

One cluster for the module (about 25 s to start); the tables are reduced (12 episodes). The
worker-kill test SIGKILLs the Ray worker process running a batch on the second node and checks
Ray's retry gives the same table.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from _eval_helpers import ROOT, cli_env, cli_json, reduced, table_bytes

pytest.importorskip("ray", reason="the Ray extra is not installed (pip install 'missionlog[ray]')")

from _ray_cluster import start_cluster  # noqa: E402

from missionlog.cli import main  # noqa: E402

RUNS = 2
# every test of this module on one xdist worker (make test: --dist loadgroup): one cluster, not two
pytestmark = pytest.mark.xdist_group("ray-cluster")


@pytest.fixture(scope="module")
def cluster():
    c = start_cluster()
    try:
        yield c
    finally:
        c.stop()


@pytest.fixture(scope="module")
def local_table() -> dict:
    """The reduced table on the local engine with one worker (the reference)."""
    return cli_json(reduced(RUNS, "--engine", "local", "--workers", "1"))


def test_cluster_table_is_byte_identical_to_the_local_engine(cluster, local_table) -> None:
    table = cli_json(reduced(RUNS, "--engine", "ray", "--ray-address", cluster.address, "--batch-size", "2"))
    assert table_bytes(table) == table_bytes(local_table)
    s = table["settings"]
    assert s["engine"] == "ray" and s["ray_nodes"] == 2 and s["workers"] == 2
    assert s["episodes_run"] == 3 * 2 * RUNS


FLEET = ["evaluate", "search", "--rescuers", "2", "--starts", "west,north", "--runs-per-start", "1", "--set",
         "tree_queries=50", "--max-steps", "150", "--no-progress", "--json", "--planners", "fleet_pomcp,fleet_greedy",
         "--aircraft", "1,2", "--endurance-min", "8", "--swap-min", "2"]


def test_a_fleet_evaluation_on_the_cluster_gives_the_local_table(cluster) -> None:
    """``evaluate search --aircraft`` on the two nodes, one episode a batch: every fleet size's table,
    the scaling efficiency, the coordination test and the episodes are the local engine's."""
    local = cli_json([*FLEET, "--engine", "local", "--workers", "1"])
    ray = cli_json([*FLEET, "--engine", "ray", "--ray-address", cluster.address, "--batch-size", "1"])
    assert set(ray["by_aircraft"]) == {"1", "2"}
    for k in ("1", "2"):
        assert table_bytes(ray["by_aircraft"][k]) == table_bytes(local["by_aircraft"][k])
    for key in ("scaling_efficiency", "scaling_efficiency_paired", "coordination", "episodes"):
        assert ray[key] == local[key]
    s = ray["settings"]
    assert s["engine"] == "ray" and s["ray_nodes"] == 2 and s["episodes_run"] == 8  # 2 planners, sizes, starts


def test_killing_a_worker_mid_run_gives_the_same_table(cluster, local_table, tmp_path) -> None:
    """SIGKILL the second node's worker while it runs a batch: Ray retries it; same table."""
    results = tmp_path / "run.jsonl"
    args = reduced(RUNS, "--engine", "ray", "--ray-address", cluster.address, "--batch-size", "1",
                   "--results", str(results))
    proc = subprocess.Popen([sys.executable, "-m", "missionlog", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT, env=cli_env())
    killed: list[int] = []
    try:
        deadline = time.monotonic() + 120
        while not killed and proc.poll() is None and time.monotonic() < deadline:
            for pid in cluster.worker_pids(1, running="_ray_batch"):
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)
                break
            time.sleep(0.005)
        out, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert killed, "no worker of the second node was seen running a batch"
    assert proc.returncode == 0, err[-3000:]
    table = json.loads(out)
    assert table_bytes(table) == table_bytes(local_table)
    assert table["settings"]["episodes_run"] == 3 * 2 * RUNS


def test_batch_replay_on_the_cluster_reports_a_bad_recording(cluster, tmp_path, capsys) -> None:
    """A bad recording is one failed line; the good one replays identically on the cluster."""
    assert main(["simulate", "--rescuer", "1", "--start", "north", "--planner", "greedy",
                 "--set", "max_steps=30", "-o", str(tmp_path / "good.mcap")]) == 0
    (tmp_path / "bad.mcap").write_bytes(b"not an mcap at all")
    capsys.readouterr()
    # the cluster named by RAY_ADDRESS, as Ray documents it (no --ray-address)
    proc = subprocess.run([sys.executable, "-m", "missionlog", "batch", "replay", str(tmp_path), "--engine", "ray",
                           "--no-progress", "--json"],
                          capture_output=True, text=True, timeout=300, cwd=ROOT,
                          env={**cli_env(), "RAY_ADDRESS": cluster.address})
    assert proc.returncode == 1, proc.stderr[-3000:]
    out = json.loads(proc.stdout)
    by_name = {os.path.basename(r["recording"]): r for r in out["results"]}
    assert by_name["good.mcap"]["passed"] and by_name["good.mcap"]["report"]["identical"]
    assert not by_name["bad.mcap"]["ok"] and "MCAP" in by_name["bad.mcap"]["error"]
    assert out["summary"] | {} == {**out["summary"], "recordings": 2, "passed": 1, "failed": 1, "engine": "ray",
                                   "ray_address": cluster.address, "ray_nodes": 2}


def test_without_an_address_a_local_ray_is_started_and_stopped() -> None:
    """No --ray-address, no RAY_ADDRESS: a new local Ray instance (1 CPU) runs the table, same bytes."""
    tiny = ["evaluate", "search", "--rescuers", "2", "--starts", "west", "--runs-per-start", "2",
            "--planners", "greedy,lawnmower", "--max-steps", "60", "--no-progress", "--json"]
    local = cli_json([*tiny, "--workers", "1"])
    on_ray = cli_json([*tiny, "--engine", "ray", "--workers", "1"])
    assert table_bytes(on_ray) == table_bytes(local)
    assert on_ray["settings"]["ray_address"] == "local" and on_ray["settings"]["ray_nodes"] == 1


def test_bench_reports_ray_overhead_ratio() -> None:
    """``missionlog bench --json`` gains ray_overhead_ratio (local Ray, 2 CPUs, vs 2 local workers)."""
    figures = cli_json(["bench", "--suites", "distributed", "--quick", "--json"], timeout=600)
    assert {"ray_overhead_ratio", "ray_overhead_ratio_cold", "ray_table_s", "local_table_s", "ray_init_s"} <= set(figures)
    # the ratio is the two reported medians' (the bench itself checked the two tables are equal);
    # how large it is depends on the machine's load, so that is the bench's to report, not a test's
    # to bound (a run beside a 2-worker evaluation measured 24)
    assert figures["ray_table_s"] > 0 and figures["local_table_s"] > 0
    ratio = figures["ray_table_s"] / figures["local_table_s"]
    assert abs(figures["ray_overhead_ratio"] - ratio) <= 0.01 * ratio + 1e-3


def test_every_node_listens_on_loopback_only(cluster) -> None:
    """Issue #28: no process of the two-node test cluster listens outside 127.0.0.0/8 (after a table ran)."""
    import psutil
    from test_reliability_ray import loopback

    cli_json(["evaluate", "search", "--rescuers", "2", "--starts", "west", "--runs-per-start", "1",
              "--planners", "greedy", "--max-steps", "30", "--no-progress", "--json", "--engine", "ray",
              "--ray-address", cluster.address])
    seen = set()
    for pid in cluster.pids():
        try:
            proc = psutil.Process(pid)
            seen |= {(proc.name(), c.laddr.ip, c.laddr.port) for c in proc.net_connections(kind="inet")
                     if c.status == psutil.CONN_LISTEN}
        except psutil.Error:
            continue
    assert sum(1 for name, _, _ in seen if name == "raylet") >= 2 and any(n == "gcs_server" for n, _, _ in seen), seen
    assert not [s for s in seen if not loopback(s[1])], seen
