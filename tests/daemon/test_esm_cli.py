"""``motiond check``, ``motiond diagram`` and ``motiond trace`` on real files."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from motiond.daemon import cli
from motiond.daemon.commands.esm import examples

SHIPPED = {
    "biped_case1", "biped_case1_mutant_skip_wait", "biped_case2", "biped_case2_mutant_deadlock",
    "biped_case2_thesis", "crossing", "crossing_mutant_skip_wait",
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
