"""``motiond check``, ``motiond diagram`` and ``motiond trace`` on real files."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from motiond.daemon import cli
from motiond.daemon.commands.esm import examples

SHIPPED = {
    "biped_case1", "biped_case1_mutant_skip_wait", "biped_case2", "biped_case2_mutant_deadlock",
    "biped_case2_thesis", "crossing", "crossing_mutant_skip_wait", "pick_composite",
}  # fmt: skip


def run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = cli.main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_the_thesis_examples_ship_inside_the_package() -> None:
    assert set(examples()) == SHIPPED
    for path in examples().values():
        assert path.is_file()


@pytest.mark.parametrize("name", ["biped_case1", "biped_case2", "crossing"])
def test_check_passes_the_thesis_models(name: str, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(["check", name], capsys)
    assert code == 0, out
    assert out.startswith(f"examples/{name}.yaml: OK (mode both;")


@pytest.mark.parametrize(
    "name",
    [
        "biped_case1_mutant_skip_wait",
        "biped_case2_mutant_deadlock",
        "crossing_mutant_skip_wait",
        "biped_case2_thesis",
    ],
)
def test_check_rejects_the_mutants_with_a_counterexample(
    name: str, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out, _ = run(["check", name], capsys)
    assert code == 1
    assert "FAILED" in out.splitlines()[0]
    assert "shortest counterexample" in out
    assert f"examples/{name}.yaml:" in out


def test_counterexamples_as_mermaid_sequence_diagrams(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(["check", "crossing_mutant_skip_wait", "--mermaid"], capsys)
    assert code == 1
    diagram = out[out.index("sequenceDiagram") :]
    assert "Note over environment: tick 20" in diagram
    assert "controller->>light1: n1!rg" in diagram


def test_strict_fails_a_property_that_holds_only_because_of_timing(
    capsys: pytest.CaptureFixture[str],
) -> None:
    code, out, err = run(["check", "crossing", "--strict"], capsys)
    assert code == 1
    assert "holds only because of priorities/timing" in out
    assert "--strict" in err


def test_a_bad_file_is_a_load_error_with_its_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("machines:\n  m:\n    states: [A, B]\n    transitions: ['A -> C']\n")
    code, _, err = run(["check", str(bad)], capsys)
    assert code == 2
    assert f"{bad}:4:" in err
    assert "unknown state 'C'" in err


def test_a_budget_too_small_fails_as_not_exhaustively_verified(
    capsys: pytest.CaptureFixture[str],
) -> None:
    code, out, _ = run(["check", "biped_case2", "--max-states", "5"], capsys)
    assert code == 1
    assert "NOT EXHAUSTIVELY VERIFIED" in out


def test_a_rig_config_with_a_behaviour_section_is_checked(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rig = tmp_path / "lamp.yaml"
    rig.write_text(
        "name: lamp\nbehaviour:\n  inputs: {client: [hop]}\n  machines:\n    lamp:\n"
        "      states: [Idle, Hopping]\n      transitions:\n"
        "        - 'Idle -> Hopping on hop: motion.play(jump)'\n"
        "        - 'Hopping -> Idle on finished(jump)'\n"
    )
    code, out, _ = run(["check", str(rig)], capsys)
    assert code == 0, out


def test_diagrams(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(["diagram", "biped_case1", "--format", "dot"], capsys)
    assert code == 0
    assert out.startswith("digraph behaviour {")
    assert "cluster_controller" in out
    code, out, _ = run(["diagram", "biped_case1", "--format", "mermaid"], capsys)
    assert out.startswith("stateDiagram-v2")
    assert "controller_L2 --> controller_L3 : when y_left == S / c_right!lift" in out
    code, out, _ = run(["diagram", "crossing", "--composition"], capsys)
    assert out.startswith("flowchart LR")
    assert "controller -- n1 --> light1" in out


def test_trace_runs_the_engine_on_timed_inputs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    inputs = tmp_path / "in.yaml"
    inputs.write_text(
        "ticks: 12\nauto_finish: 2\ninputs:\n  - {tick: 2, client: walk}\n"
        "  - {tick: 3, client: walk}\n"
    )
    code, out, _ = run(["trace", "biped_case2", "--inputs", str(inputs)], capsys)
    assert code == 0
    assert "tick 2: trunk=M leg_left=S leg_right=T controller=L3" in out
    assert "output motion.play(step_right)" in out
    assert "reject ClientEvent(label='walk', value=None): not accepted now (trunk is M)" in out
    code, out, _ = run(
        ["trace", "biped_case2", "--inputs", str(inputs), "--format", "json"], capsys
    )
    ticks = [json.loads(line) for line in out.splitlines()]
    played = [o["args"][0] for t in ticks for o in t["outputs"] if o["command"] == "motion.play"]
    assert played[:4] == ["step_right", "step_left", "step_right", "step_left"]
    code, out, _ = run(
        ["trace", "biped_case2", "--inputs", str(inputs), "--format", "mermaid"], capsys
    )
    assert out.startswith("sequenceDiagram")
    assert "controller->>leg_right: c_right!lift" in out


def test_a_bad_inputs_file_names_its_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    inputs = tmp_path / "in.yaml"
    inputs.write_text("inputs:\n  - {tick: 0, client: walk}\n")
    code, _, err = run(["trace", "biped_case2", "--inputs", str(inputs)], capsys)
    assert code == 2
    assert f"{inputs}:2:" in err


# ------------------------------------------------------------------ hostile files, exit codes

LAUGHS = "\n".join(
    ['a0: &a0 "lol"'] + [f"a{k}: &a{k} [{', '.join([f'*a{k - 1}'] * 9)}]" for k in range(1, 10)]
)


@pytest.mark.parametrize(
    ("content", "expected"),
    [
        (b"machines:\n  m:\n    states: [A, \xff]\n", "byte offset 31 (line 3, column 17)"),
        (LAUGHS.encode(), "aliases expand to more than 10000 values"),
        (b"a: &x [*x]\n", "refers to itself"),
        (b"# pad\n" * 200_000, "a config or behaviour file may be at most 1048576 bytes"),
        (b"[" * 5000 + b"]" * 5000, "nested more than 64 deep"),
    ],
    ids=["latin1", "billion-laughs", "recursive-alias", "1.2MB", "deep"],
)
@pytest.mark.parametrize("command", ["check", "diagram"])
def test_a_hostile_file_is_refused_with_exit_2_and_one_line(
    command: str,
    content: bytes,
    expected: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_bytes(content)
    code, out, err = run([command, str(bad)], capsys)
    assert code == 2
    assert out == ""
    assert err.startswith(f"motiond: {bad}")
    assert expected in err
    assert "Traceback" not in err
    assert len(err.splitlines()) == 1


def test_check_config_refuses_a_non_utf8_config_with_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "rig.yaml"
    bad.write_bytes(b"name: lamp\n# caf\xe9\n")
    code, _out, err = run(["check-config", str(bad)], capsys)
    assert code == 2
    assert f"{bad}:2: (file): is not UTF-8 text: byte 0xe9 at byte offset 16" in err


def test_a_hostile_inputs_file_for_trace_is_refused_with_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    inputs = tmp_path / "inputs.yaml"
    for text, expected in (
        ("ticks: 99999999999\n", "ticks must be an integer in 1..100000"),
        ("inputs:\n  - {tick: 10000000000, client: walk}\n", "tick must be an integer in 1.."),
        ("ticks: many\n", "ticks must be an integer"),
        ("inputs: 5\n", "inputs: is a list"),
    ):
        inputs.write_text(text, encoding="utf-8")
        code, _, err = run(["trace", "biped_case2", "--inputs", str(inputs)], capsys)
        assert code == 2, err
        assert expected in err
        assert "Traceback" not in err


def test_an_internal_error_exits_70_with_one_line_and_the_traceback_in_a_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from motiond.daemon.commands import esm as esm_command

    def broken(*args: object, **kwargs: object) -> None:
        raise RuntimeError("the checker broke")

    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path / "state"))
    monkeypatch.setattr(esm_command, "check", broken)
    code, _out, err = run(["check", "biped_case2"], capsys)
    assert code == 70
    assert len(err.splitlines()) == 1
    assert "internal error (RuntimeError: the checker broke)" in err
    assert "Traceback" not in err
    (crash,) = (tmp_path / "state" / "motiond").glob("crash-check-*.txt")
    assert str(crash) in err
    details = crash.read_text(encoding="utf-8")
    assert "Traceback (most recent call last)" in details
    assert "RuntimeError: the checker broke" in details


@pytest.mark.parametrize(
    ("argv", "code"),
    [
        (["check", "biped_case2"], 0),
        (["check", "biped_case2_mutant_deadlock", "--mermaid"], 1),
        (["diagram", "crossing"], 0),
    ],
)
def test_a_closed_stdout_keeps_the_verdict_and_prints_no_traceback(
    argv: list[str], code: int
) -> None:
    read_end, write_end = os.pipe()
    os.close(read_end)  # the reader is gone before the first byte, as with `| head -0`
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "motiond.daemon.cli", *argv],
            stdout=write_end,
            stderr=subprocess.PIPE,
            timeout=120,
            check=False,
        )
    finally:
        os.close(write_end)
    assert proc.stderr.decode() == ""
    assert proc.returncode == code


def test_the_daemon_refuses_a_network_it_cannot_verify_within_its_budget(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Start-up (check-config runs the daemon's loaders): ten free fingers (4^10 states) with
    a half-second budget are refused, saying so and how to raise it."""
    import yaml

    from motiond.configs import __file__ as configs_init

    rig = yaml.safe_load((Path(configs_init).parent / "luxo.yaml").read_text(encoding="utf-8"))
    fingers = {
        f"f{i}": {
            "states": ["Open", "Closing", "Closed", "Opening"],
            "transitions": [
                "Open -> Closing", "Closing -> Closed", "Closed -> Opening", "Opening -> Open"
            ],
        }
        for i in range(10)
    }  # fmt: skip
    # a goal naming every finger makes them distinguishable: no symmetry reduction
    home = " and ".join(f"f{i} == Open" for i in range(10))
    rig["behaviour"] = {
        "machines": fingers,
        "always_can_reach": home,
        "check": {"max_seconds": 0.5},
    }
    path = tmp_path / "hand.yaml"
    path.write_text(yaml.safe_dump(rig), encoding="utf-8")
    code, _, err = run(["check-config", str(path)], capsys)
    assert code == 2
    assert (
        "behaviour: the network is not exhaustively verified within its time budget of 0.5 s" in err
    )
    assert "raise check: {max_states, max_seconds, max_memory}" in err
    assert "Traceback" not in err
