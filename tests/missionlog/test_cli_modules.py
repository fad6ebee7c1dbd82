"""A verb or bench suite whose module is missing fails loudly (one line, exit 1), never silently skipped."""

from __future__ import annotations

import pytest

from missionlog import bench, cli


def test_a_missing_verb_module_is_a_broken_install(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture) -> None:
    monkeypatch.setattr(cli, "VERB_MODULES", (*cli.VERB_MODULES, "no_such_verb"))
    assert cli.main(["info", "--help"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "broken installation" in err[0] and "missionlog.cli.no_such_verb" in err[0]


def test_a_missing_bench_suite_module_is_a_broken_install(monkeypatch: pytest.MonkeyPatch,
                                                         capsys: pytest.CaptureFixture) -> None:
    monkeypatch.setattr(bench, "SUITES", (*bench.SUITES, "no_such_suite"))
    assert "no_such_suite" in bench.available_suites()  # listed, not filtered out
    assert cli.main(["bench", "--suites", "no_such_suite", "--quick"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "missionlog.bench.no_such_suite" in err[0]
