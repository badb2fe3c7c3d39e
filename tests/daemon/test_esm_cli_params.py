"""``motiond check|diagram|trace --param NAME=VALUE`` and a rig whose behaviour is a file with
its own parameters (``behaviour: {file: …, params: {…}}``), checked offline."""

from __future__ import annotations

import shutil
from importlib import resources
from pathlib import Path

import pytest

from motiond.daemon import cli

EXAMPLES = Path(str(resources.files("motiond.controllers.esm") / "examples"))


def run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = cli.main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_a_param_override_is_checked_with_the_assumptions(
    capsys: pytest.CaptureFixture[str],
) -> None:
    code, out, _ = run(["check", "crossing", "--param", "green=5s", "--mode", "engine"], capsys)
    assert code == 0
    assert out.startswith("examples/crossing.yaml: OK")
    code, _, err = run(["check", "crossing", "--param", "green=0.5 s"], capsys)
    assert code == 2
    assert "assumption 'yellow < green' does not hold" in err
    assert "green = 0.5 s (--param, overriding examples/crossing.yaml:" in err
    code, _, err = run(["check", "crossing", "--param", "gren"], capsys)
    assert (code, err.strip()) == (2, "motiond: --param: gren: expected NAME=VALUE, e.g. green=20s")
    code, _, err = run(["check", "crossing", "--param", "gren=5s"], capsys)
    assert code == 2
    assert "no parameter 'gren'" in err
    assert "did you mean 'green'" in err


def test_a_trace_runs_with_the_overridden_timers(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    inputs = tmp_path / "in.yaml"
    inputs.write_text("ticks: 200\ninputs: []\n", encoding="utf-8")
    argv = ["trace", "crossing", "--inputs", str(inputs), "--format", "json"]
    _, plain, _ = run(argv, capsys)
    _, slow, _ = run([*argv, "--param", "yellow=2s"], capsys)
    # the controller's first step: after yellow = 1 s = 20 ticks at 20 Hz, then 2 s = 40 ticks
    assert '"tick": 20' in plain
    assert '"tick": 40' in slow
    assert slow != plain
    code, out, _ = run(["diagram", "crossing", "--param", "yellow=2s"], capsys)
    assert code == 0
    assert "after(yellow)" in out


def test_a_rig_naming_a_behaviour_file_is_checked_with_its_params(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    shutil.copy(EXAMPLES / "crossing.yaml", tmp_path / "crossing.yaml")
    rig = tmp_path / "rig.yaml"
    rig.write_text("behaviour:\n  file: crossing.yaml\n  params:\n    yellow: 4 s\n")
    code, _, err = run(["check", str(rig)], capsys)
    assert code == 2
    assert f"yellow = 4 s ({rig}:4, overriding {tmp_path / 'crossing.yaml'}:" in err
    code, out, _ = run(["check", str(rig), "--param", "yellow=2 s", "--mode", "engine"], capsys)
    assert code == 0, out
    assert "OK" in out
