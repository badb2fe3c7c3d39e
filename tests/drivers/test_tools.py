"""Scan, doctor, the adapter check and start-up planning."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from motiond.drivers import (
    BusConfig,
    CommandMode,
    ConfigurationError,
    JointCalibration,
    Protocol,
    ServoConfig,
    model_by_name,
)
from motiond.drivers.adapter import latency_warning, read_latency_timer, request_low_latency
from motiond.drivers.scan import doctor, scan_port
from motiond.drivers.startup import plan_configuration
from motiond.sim_backend import ServoSpec, SimulatedBus


def test_scan_finds_every_servo_with_model_firmware_and_baud() -> None:
    sim = SimulatedBus(
        [ServoSpec(1, "xl330_m288"), ServoSpec(5, "xm430_w350"), ServoSpec(9, "sts3215")],
        baudrate=57_600,
    )
    found = scan_port("sim", serial=sim.port, clock=sim.clock.now, ids=range(12),
                      bauds=[1_000_000, 57_600])  # fmt: skip
    got = {(f.servo_id, f.protocol, f.baud, f.model) for f in found}
    assert got == {
        (1, Protocol.DYNAMIXEL_2, 57_600, "XL330-M288"),
        (5, Protocol.DYNAMIXEL_2, 57_600, "XM430-W350"),
        (9, Protocol.FEETECH, 57_600, "STS3215"),
    }


def test_scan_costs_wire_time_not_34_ms_per_missing_id() -> None:
    sim = SimulatedBus([ServoSpec(1, "xl330_m288")], baudrate=1_000_000)
    t0 = sim.clock.now()
    scan_port("sim", serial=sim.port, clock=sim.clock.now, protocols=[Protocol.DYNAMIXEL_2],
              bauds=[1_000_000], ids=range(100), timeout=0.002)  # fmt: skip
    per_id = (sim.clock.now() - t0) / 100
    # ping wire time (≈0.24 ms) + the longest Return Delay Time (0.508 ms: a scan meets servos
    # at factory settings) + 2 ms timeout ≈ 2.75 ms; the SDK waits ≈34 ms
    assert per_id < 0.0028


def test_scan_of_scs0009_decodes_its_big_endian_model_number() -> None:
    sim = SimulatedBus([ServoSpec(3, "scs0009")])
    found = scan_port("sim", serial=sim.port, clock=sim.clock.now, protocols=[Protocol.FEETECH],
                      bauds=[1_000_000], ids=range(5))  # fmt: skip
    assert [(f.servo_id, f.model, f.model_number) for f in found] == [(3, "SCS0009", 1284)]


def test_doctor_reports_return_delay_and_voltage(tmp_path: Path) -> None:
    sim = SimulatedBus([ServoSpec(1, "xl330_m288", return_delay_us=500)])
    findings = doctor("sim", Protocol.DYNAMIXEL_2, 1_000_000, ids=range(3), serial=sim.port,
                      clock=sim.clock.now, sysfs_root=str(tmp_path))  # fmt: skip
    text = "\n".join(f"{f.level} {f.message}" for f in findings)
    assert "warning ID 1: return delay 500 µs" in text
    assert "supply 5.0 V" in text


def test_doctor_says_when_nothing_answers(tmp_path: Path) -> None:
    sim = SimulatedBus([ServoSpec(1, "xl330_m288")])
    findings = doctor("sim", Protocol.DYNAMIXEL_2, 57_600, ids=range(3), serial=sim.port,
                      clock=sim.clock.now, sysfs_root=str(tmp_path))  # fmt: skip
    assert findings[-1].level == "error"
    assert "no servo answered" in findings[-1].message


def _sysfs(root: Path, tty: str, value: str) -> Path:
    d = root / "bus" / "usb-serial" / "devices" / tty
    d.mkdir(parents=True)
    (d / "latency_timer").write_text(value + "\n")
    return d / "latency_timer"


def test_latency_timer_warning_and_fix(tmp_path: Path) -> None:
    path = _sysfs(tmp_path, "ttyUSB0", "16")
    lt = read_latency_timer("/dev/ttyUSB0", str(tmp_path))
    assert lt is not None
    assert lt.latency == pytest.approx(0.016)
    warning = latency_warning("/dev/ttyUSB0", str(tmp_path))
    assert warning is not None
    assert "16 ms" in warning
    assert f"echo 1 | sudo tee {path}" in warning
    assert request_low_latency("/dev/ttyUSB0", str(tmp_path))
    assert path.read_text().strip() == "1"
    assert latency_warning("/dev/ttyUSB0", str(tmp_path)) is None
    assert read_latency_timer("/dev/ttyACM0", str(tmp_path)) is None  # not FTDI


def _bus(*servos: ServoConfig, **kw: object) -> BusConfig:
    return BusConfig("p", Protocol.DYNAMIXEL_2, servos, **kw)  # type: ignore[arg-type]


def test_plan_writes_return_delay_mode_and_limits_in_ticks() -> None:
    m = model_by_name("XL330-M288")
    cfg = ServoConfig(1, "XL330-M288", min_position=-math.pi / 2, max_position=math.pi / 4)
    plan = {w.name: w.value for w in plan_configuration(cfg, m, _bus(cfg))}
    assert plan["Return Delay Time"] == 0
    assert plan["Operating Mode"] == 3
    assert plan["Min Position Limit"] == 2048 - 1024
    assert plan["Max Position Limit"] == 2048 + 512


def test_plan_swaps_limits_for_a_reversed_joint() -> None:
    m = model_by_name("XL330-M288")
    cfg = ServoConfig(1, "XL330-M288", min_position=-0.5, max_position=1.0,
                      calibration=JointCalibration(direction=-1))  # fmt: skip
    plan = {w.name: w.value for w in plan_configuration(cfg, m, _bus(cfg))}
    assert plan["Min Position Limit"] == 2048 - round(1.0 / (2 * math.pi / 4096))
    assert plan["Max Position Limit"] == 2048 + round(0.5 / (2 * math.pi / 4096))


def test_plan_refuses_what_the_model_cannot_do() -> None:
    m = model_by_name("XL430-W250")
    cfg = ServoConfig(1, "XL430-W250", mode=CommandMode.CURRENT_BASED_POSITION)
    with pytest.raises(ConfigurationError, match=r"no current_based_position mode \(it has:"):
        plan_configuration(cfg, m, _bus(cfg))
    cfg = ServoConfig(1, "XL430-W250", gains={"Position Q Gain": 5})
    with pytest.raises(ConfigurationError, match=r"its gains are: .*Position P Gain"):
        plan_configuration(cfg, m, _bus(cfg))
    cfg = ServoConfig(1, "XL430-W250", min_position=-4.0, max_position=0.0)
    with pytest.raises(ConfigurationError, match="seam"):
        plan_configuration(cfg, m, _bus(cfg))


def test_bus_config_rejects_duplicates_and_bad_watchdog() -> None:
    s = ServoConfig(1, "XL330-M288")
    with pytest.raises(ConfigurationError, match="duplicate servo IDs"):
        _bus(s, s)
    with pytest.raises(ConfigurationError, match="watchdog_period"):
        _bus(s, watchdog_period=5.0)


def test_motiond_scan_command_on_a_simulated_bus(capsys: pytest.CaptureFixture[str]) -> None:
    from motiond.daemon.cli import main

    code = main(["scan", "--port", "sim", "--sim", "xl330_m288:1,2", "--sim", "sts3215:7",
                 "--baud", "1000000", "--ids", "0-9"])  # fmt: skip
    out = capsys.readouterr().out.splitlines()
    assert code == 0
    assert out[0].split("\t") == ["id", "protocol", "baud", "model", "model_number", "firmware"]
    rows = {tuple(line.split("\t")[:4]) for line in out[1:]}
    assert rows == {("1", "dynamixel2", "1000000", "XL330-M288"),
                    ("2", "dynamixel2", "1000000", "XL330-M288"),
                    ("7", "feetech", "1000000", "STS3215")}  # fmt: skip


def test_motiond_doctor_command_exit_code(capsys: pytest.CaptureFixture[str]) -> None:
    from motiond.daemon.cli import main

    assert main(["doctor", "--port", "sim", "--sim", "xl330_m288:1", "--ids", "0-3"]) == 0
    assert "ID 1: XL330-M288" in capsys.readouterr().out
    assert main(["doctor", "--port", "sim", "--sim", "xl330_m288:1", "--ids", "2-3"]) == 1


def test_motiond_models_lists_capabilities(capsys: pytest.CaptureFixture[str]) -> None:
    from motiond.daemon.cli import main

    assert main(["models"]) == 0
    rows = {line.split("\t")[0]: line.split("\t") for line in capsys.readouterr().out.splitlines()}
    assert rows["XL430-W250"][4] == "no"  # no current sensing
    assert rows["XL330-M288"][5] == "46"  # Fast Sync Read from firmware 46
    assert rows["STS3215"][2] == "feetech"
