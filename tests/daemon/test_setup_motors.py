"""``motiond setup-motors``: a bag of factory servos becomes a rig's bus, one servo at a time.

In process, on the simulator's line with the bundled rigs' configs: every servo of the rig is
fresh from the box (ID 1, factory baud) and unplugged; each prompt "connect only the X servo"
is answered by plugging X in alone, as a user does.  Oracles: the unmodified vendor SDK pinging
and reading every servo at the rig's rate once all are plugged in, the simulator's EEPROM bytes
for "nothing written", and the progress file.  The same through real processes (``motiond sim
--factory --unplugged`` on a pty): tests/journey/test_setup.py.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import dynamixel_sdk as dxl
import pytest
import scservo_sdk as scs

from motiond import drivers
from motiond.controllers.config_source import ConfigError
from motiond.daemon import cli
from motiond.daemon.commands.setup_motors import (
    EXIT_CANNOT_RUN,
    EXIT_DONE,
    EXIT_REFUSED,
    plan,
    progress_path,
    run_setup,
)
from motiond.daemon.rig_config import RigConfig
from motiond.daemon.rig_loader import load_rig_file
from motiond.daemon.rigs import bundled_configs
from motiond.sim_backend import ServoSpec, SimulatedBus, VirtualClock
from motiond.sim_backend.servo import SimServo
from tests.sim_backend.conftest import DxlSimPort, ScsSimPort

PROMPT = re.compile(r"^connect only the (\w+) servo \((\S+), will become ID (\d+) at (\d+) bit/s\)")


class Bench:
    """The rig's servos in a bag (factory state, unplugged) and the line they go on."""

    def __init__(self, rig: RigConfig, models: dict[str, str] | None = None) -> None:
        self.rig = rig
        specs = []
        for k, s in enumerate(rig.servos.values()):
            model = (models or {}).get(s.name, s.model).lower().replace("-", "_")
            specs.append(ServoSpec(s.id, model, factory=True, position=0.05 * (k + 1)))
        bus = next(iter(rig.buses.values()))
        self.bus = SimulatedBus(specs, baudrate=bus.baud, clock=VirtualClock())
        self.by_name = dict(zip(rig.servos, self.bus.servos, strict=True))
        self.prompts: list[str] = []
        for servo in self.bus.servos:
            servo.power(False, 0.0)

    def plug(self, *names: str) -> None:
        """These servos' cables in, every other one out; wait until they have booted."""
        now = self.bus.clock.now()
        for name, s in self.by_name.items():
            s.power(name in names, now)
        booted = max((s.boot_until for s in self.bus.servos if s.powered), default=now)
        self.bus.step(max(0.0, booted - now) + 0.01)

    def alone(self, text: str) -> str:
        """Answer a prompt as the user does: plug in only the servo it names."""
        self.prompts.append(text)
        m = PROMPT.match(text)
        assert m is not None, text
        joint = m.group(1)
        servo = next(s for s in self.rig.joints.values() if s.name == joint).servo
        self.plug(servo or joint)
        return ""

    def open_line(self, port: str, baud: int) -> drivers.SerialLike:
        return self.bus.port

    def run(self, progress: Path, **kw: Any) -> tuple[int, list[str]]:
        out: list[str] = []
        kw.setdefault("prompt", self.alone)
        steps = kw.pop("steps", None) or plan(self.rig)
        code = run_setup(self.rig, steps, open_line=self.open_line, progress=progress,
                         clock=self.bus.clock.now, out=out.append, **kw)  # fmt: skip
        return code, out

    def sdk_reads(self) -> dict[int, tuple[int, int]]:
        """With every servo plugged in: (model number, Baud Rate value) by ID, read by the
        unmodified SDK at the rig's rate."""
        self.plug(*self.by_name)
        family = self.bus.servos[0].family
        port = (ScsSimPort if family == "feetech" else DxlSimPort)("sim")
        port.bus = self.bus
        port.baudrate = int(self.bus.baudrate)
        assert port.openPort()
        ph = scs.PacketHandler(0) if family == "feetech" else dxl.PacketHandler(2.0)
        baud_addr = 6 if family == "feetech" else 8
        out = {}
        for sid in range(1, 8):
            number, comm, _ = ph.ping(port, sid)
            if comm == 0:
                value, comm, _ = ph.read1ByteTxRx(port, sid, baud_addr)
                assert comm == 0
                out[sid] = (number, value)
        return out


def eeprom(servo: SimServo) -> bytes:
    return bytes(servo.table.memory[: servo.info.table.eeprom_end])


@pytest.fixture
def luxo() -> RigConfig:
    return load_rig_file(bundled_configs()["luxo"])


@pytest.mark.parametrize(("rig_name", "model_number", "baud_value"),
                         [("luxo", 1200, 3), ("luxo-feetech", 777, 0)])  # fmt: skip
def test_every_servo_ends_at_its_config_id_and_baud(
    tmp_path: Path, rig_name: str, model_number: int, baud_value: int
) -> None:
    rig = load_rig_file(bundled_configs()[rig_name])
    bench = Bench(rig)
    progress = tmp_path / "progress.json"
    code, out = bench.run(progress)
    assert code == EXIT_DONE, out
    assert [PROMPT.match(p).group(1) for p in bench.prompts] == [  # type: ignore[union-attr]
        "base_yaw", "shoulder", "elbow", "head",
    ]  # fmt: skip
    assert bench.prompts[1] == (
        f"connect only the shoulder servo ({rig.servos['shoulder'].model}, will become ID 2 at "
        "1000000 bit/s), then press Enter "
    )
    assert out[-1].startswith(f"every servo of {rig.name} is set up: connect them all")
    # 1 Mbps (Dynamixel 3, Feetech 0): the servos' Baud Rate item, read by the vendor's SDK
    assert bench.sdk_reads() == dict.fromkeys((1, 2, 3, 4), (model_number, baud_value))
    done = json.loads(progress.read_text())["done"]
    assert done["elbow"] == {"id": 3, "baud": 1_000_000, "model": rig.servos["elbow"].model,
                             "port": rig.buses["main"].port}  # fmt: skip


def test_an_interruption_then_a_rerun_resumes_where_it_stopped(
    tmp_path: Path, luxo: RigConfig
) -> None:
    bench = Bench(luxo)
    progress = tmp_path / "progress.json"

    def until_third(text: str) -> str:
        if len(bench.prompts) == 2:
            raise KeyboardInterrupt("Ctrl+C at the elbow's prompt")
        return bench.alone(text)

    with pytest.raises(KeyboardInterrupt, match="Ctrl\\+C at the elbow's prompt"):
        bench.run(progress, prompt=until_third)
    assert set(json.loads(progress.read_text())["done"]) == {"base_yaw", "shoulder"}
    bench.prompts.clear()
    code, out = bench.run(progress)
    assert code == EXIT_DONE, out
    assert out[0].startswith("base_yaw: set up earlier (ID 1 at 1000000 bit/s;")
    assert out[1].startswith("shoulder: set up earlier")
    assert [PROMPT.match(p).group(1) for p in bench.prompts] == ["elbow", "head"]  # type: ignore[union-attr]
    assert bench.sdk_reads() == dict.fromkeys((1, 2, 3, 4), (1200, 3))


def test_a_servo_already_set_up_is_recognised_without_the_progress_file(
    tmp_path: Path, luxo: RigConfig
) -> None:
    bench = Bench(luxo)
    assert bench.run(tmp_path / "a.json")[0] == EXIT_DONE
    before = {n: eeprom(s) for n, s in bench.by_name.items()}
    code, out = bench.run(tmp_path / "b.json", as_json=True)
    assert code == EXIT_DONE
    doc = json.loads("\n".join(out))
    assert [s["status"] for s in doc["servos"]] == ["already set up"] * 4
    assert [s["wrote"] for s in doc["servos"]] == [[]] * 4
    assert {n: eeprom(s) for n, s in bench.by_name.items()} == before


def test_two_motors_on_the_bus_are_refused_and_nothing_is_written(
    tmp_path: Path, luxo: RigConfig
) -> None:
    bench = Bench(luxo)
    before = {n: eeprom(s) for n, s in bench.by_name.items()}

    def two(text: str) -> str:
        bench.plug("base_yaw", "shoulder")  # the user left the first one connected
        return ""

    progress = tmp_path / "progress.json"
    code, out = bench.run(progress, prompt=two, as_json=True)
    assert code == EXIT_REFUSED
    doc = json.loads("\n".join(out))
    first = doc["servos"][0]
    assert first["status"] == "refused"
    assert "more than one as ID 1 at 57600 bit/s" in first["error"]
    assert "Connect only the base_yaw servo" in first["error"]
    assert len(doc["servos"]) == 1  # it stopped there
    assert {n: eeprom(s) for n, s in bench.by_name.items()} == before
    assert not progress.exists()


def test_a_wrong_model_is_refused_naming_joint_expected_and_found(
    tmp_path: Path, luxo: RigConfig
) -> None:
    bench = Bench(luxo, models={"elbow": "XL430-W250"})
    code, out = bench.run(tmp_path / "p.json")
    assert code == EXIT_REFUSED
    assert out[-1].startswith(
        "elbow: refused: bus /dev/ttyUSB0, servo ID 1: elbow: the config says XL330-M288 but "
        "the servo connected is XL430-W250, ID 1 at 57600 bit/s"
    )
    assert eeprom(bench.by_name["elbow"])[7] == 1  # still ID 1: nothing written
    assert set(json.loads((tmp_path / "p.json").read_text())["done"]) == {"base_yaw", "shoulder"}


def test_one_joint_without_prompts(tmp_path: Path, luxo: RigConfig) -> None:
    bench = Bench(luxo)
    bench.plug("head")
    code, out = bench.run(tmp_path / "p.json", yes=True, steps=plan(luxo, ["head"]),
                          prompt=lambda _: pytest.fail("asked"))  # fmt: skip
    assert code == EXIT_DONE
    assert out[0] == (
        "head: found ID 1 at 57600 bit/s (XL330-M288, firmware 53); wrote ID and Baud Rate "
        "(EEPROM, torque off); now ID 4 at 1000000 bit/s, read back"
    )
    assert out[1] == "still to set up: base_yaw, shoulder, elbow"
    assert bench.by_name["head"].id == 4


def test_no_answer_on_stdin_says_to_use_yes(tmp_path: Path, luxo: RigConfig) -> None:
    def eof(_: str) -> str:
        raise EOFError

    code, out = Bench(luxo).run(tmp_path / "p.json", prompt=eof)
    assert code == EXIT_REFUSED
    assert "run with --yes (and --joint NAME)" in out[-1]


def test_unknown_joint_and_bad_baud_are_config_errors(luxo: RigConfig, tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"no joint or servo wrist; the rig has base_yaw"):
        plan(luxo, ["wrist"])
    text = bundled_configs()["luxo-feetech"].read_text().replace("baud: 1000000", "baud: 57600")
    path = tmp_path / "slow.yaml"
    path.write_text(text)
    with pytest.raises(
        ConfigError, match=r"buses\.main\.baud.*servo base_yaw: .*documents agree on"
    ) as err:
        plan(load_rig_file(path))
    line = next(i for i, t in enumerate(text.splitlines(), 1) if "baud: 57600" in t)
    assert err.value.line == line


def test_progress_file_lives_in_xdg_state_home(luxo: RigConfig) -> None:
    assert progress_path(luxo, {"XDG_STATE_HOME": "/s"}) == Path(
        "/s/motiond/setup-motors-luxo.json"
    )
    assert progress_path(luxo, {}).parts[-4:] == (".local", "state", "motiond",
                                                  "setup-motors-luxo.json")  # fmt: skip


def test_the_command_line_says_when_the_port_cannot_be_opened(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path))
    text = bundled_configs()["luxo"].read_text().replace("/dev/ttyUSB0", str(tmp_path / "no"))
    config = tmp_path / "luxo.yaml"
    config.write_text(text)
    code = cli.main(["setup-motors", str(config), "--yes"])
    assert code == EXIT_CANNOT_RUN
    err = capsys.readouterr().out
    assert f"cannot open {tmp_path / 'no'}" in err
    code = cli.main(["setup-motors", "luxo", "--joint", "nose"])
    assert code == 2
    assert "no joint or servo nose" in capsys.readouterr().err
