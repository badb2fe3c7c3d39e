"""``api.zenoh`` in a rig config: off by default, loopback only when on, every mistake refused at
its file:line, and refused with the install command where the extra is missing; the query ↔ HTTP
request mapping of the bridge."""

from __future__ import annotations

import re
import sys

import pytest

from motiond.controllers.config_source import ConfigError
from motiond.daemon.api.zenoh_bridge import COMMAND_PATHS, BadQuery, request_of
from motiond.daemon.rig_loader import load_rig
from motiond.daemon.zenoh_config import (
    DEFAULT_PORT,
    INSTALL_HINT,
    ZenohConfig,
    endpoint_problem,
    is_loopback_endpoint,
)
from tests.daemon.zenoh_support import LUXO, luxo_with_api

_with_api = luxo_with_api


def _line_of(text: str, needle: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if needle in line)


def test_off_without_the_section() -> None:
    assert load_rig(LUXO, "luxo.yaml").api.zenoh is None


def test_an_empty_section_is_on_and_loopback_only() -> None:
    pytest.importorskip("zenoh", reason="the zenoh extra is not installed")
    rig = load_rig(_with_api("api:\n  zenoh: {}\n"), "luxo.yaml")
    assert rig.api.zenoh == ZenohConfig()
    assert rig.api.zenoh.listen == (f"tcp/127.0.0.1:{DEFAULT_PORT}",)
    assert rig.api.zenoh.connect == ()
    assert not rig.api.zenoh.lan()


def test_enabled_false_is_off() -> None:
    rig = load_rig(_with_api("api:\n  zenoh: {enabled: false}\n"), "luxo.yaml")
    assert rig.api.zenoh is None


def test_lan_only_by_explicit_endpoints() -> None:
    pytest.importorskip("zenoh", reason="the zenoh extra is not installed")
    api = "api:\n  zenoh:\n    listen: [tcp/192.168.1.20:7447]\n    connect: [tcp/pi.local:7447]\n"
    cfg = load_rig(_with_api(api), "luxo.yaml").api.zenoh
    assert cfg is not None
    assert cfg.listen == ("tcp/192.168.1.20:7447",)
    assert cfg.connect == ("tcp/pi.local:7447",)
    assert cfg.lan()
    assert ZenohConfig(listen=("tcp/[::1]:7447", "tcp/localhost:7000")).lan() is False


@pytest.mark.parametrize(
    ("api", "needle", "words"),
    [
        ("api:\n  zenoh:\n    lisen: [tcp/127.0.0.1:7447]\n", "lisen", "did you mean 'listen'"),
        ("api:\n  zenoh:\n    listen: [tcp/127.0.0.1]\n", "listen", "not an endpoint"),
        ("api:\n  zenoh:\n    listen: [ws/127.0.0.1:7447]\n", "listen", "protocol must be"),
        ("api:\n  zenoh:\n    listen: [tcp/127.0.0.1:70000]\n", "listen", "port must be"),
        ("api:\n  zenoh:\n    listen: tcp/127.0.0.1:7447\n", "listen", "must be a list"),
        ("api:\n  zenoh:\n    listen: []\n", "listen", "nowhere to listen"),
        ("api:\n  zenoh:\n    command_timeout: -1 s\n", "command_timeout", "must be > 0"),
        ("api:\n  zenoh:\n    max_queries: 0\n", "max_queries", "within [1, 1024]"),
        ("api:\n  zenoh: [tcp/127.0.0.1:7447]\n", "zenoh", "must be a mapping"),
    ],
)
def test_mistakes_are_refused_at_their_line(api: str, needle: str, words: str) -> None:
    pytest.importorskip("zenoh", reason="the zenoh extra is not installed")
    text = _with_api(api)
    with pytest.raises(ConfigError, match=re.escape(words)) as info:
        load_rig(text, "luxo.yaml")
    assert words in info.value.problem
    assert info.value.file == "luxo.yaml"
    assert info.value.line == _line_of(text, needle)


def test_without_the_extra_the_config_is_refused_with_the_install_command(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setitem(sys.modules, "zenoh", None)  # as where eclipse-zenoh is not installed
    text = _with_api("api:\n  zenoh: {}\n")
    with pytest.raises(ConfigError, match=re.escape(INSTALL_HINT)) as info:
        load_rig(text, "luxo.yaml")
    assert INSTALL_HINT in info.value.problem
    assert info.value.line == _line_of(text, "zenoh")


@pytest.mark.parametrize(
    ("endpoint", "ok", "loopback"),
    [
        ("tcp/127.0.0.1:7447", True, True),
        ("tcp/127.3.0.1:7447", True, True),
        ("tls/[::1]:7447", True, True),
        ("tcp/localhost:7447", True, True),
        ("quic/192.168.0.2:7447", True, False),
        ("tcp/0.0.0.0:7447", True, False),
        ("tcp/[::]:7447", True, False),
        ("tcp/pi.local:7447", True, False),
        ("tcp/127.0.0.1:0", False, True),
        ("127.0.0.1:7447", False, False),
        ("tcp/127.0.0.1:7447#iface=eth0", False, False),
    ],
)
def test_endpoints(endpoint: str, ok: bool, loopback: bool) -> None:
    assert (endpoint_problem(endpoint) is None) is ok
    assert is_loopback_endpoint(endpoint) is loopback


def test_queries_map_to_the_http_requests() -> None:
    params = "since=3;kind=transition;kind=fault"
    get = request_of("motiond/luxo", "motiond/luxo/v1/log", params, None, None, None)
    assert (get.method, get.path, get.query, get.body) == (
        "GET",
        "/v1/log",
        b"since=3&kind=transition&kind=fault",
        b"",
    )
    assert get.content_type is None
    assert get.authorization is None
    post = request_of(
        "motiond/luxo",
        "motiond/luxo/v1/event",
        "",
        b'{"label": "nod"}',
        "application/json",
        b'{"authorization": "Bearer abc"}',
    )
    assert (post.method, post.path, post.body, post.authorization) == (
        "POST",
        "/v1/event",
        b'{"label": "nod"}',
        b"Bearer abc",
    )
    assert "/v1/teach/stop" in COMMAND_PATHS
    assert "/v1/status" not in COMMAND_PATHS
    assert request_of("motiond/luxo", "motiond/luxo/v1/hold", "", b"{}", None, None).content_type
    for key, attachment in [
        ("motiond/luxo/v1/*", None),
        ("motiond/luxo/**", None),
        ("motiond/lamp/v1/status", None),
        ("motiond/luxo/v1/status", b"Bearer abc"),  # not a JSON object
    ]:
        with pytest.raises(BadQuery, match='"error"') as info:
            request_of("motiond/luxo", key, "", None, None, attachment)
        assert info.value.answer.status == 422


def test_a_taken_port_is_refused_naming_it() -> None:
    pytest.importorskip("zenoh", reason="the zenoh extra is not installed")
    import socket

    from motiond.daemon.zenoh_server import ZenohStartError, open_session

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        endpoint = f"tcp/127.0.0.1:{taken.getsockname()[1]}"
        with pytest.raises(ZenohStartError, match=re.escape(endpoint)) as info:
            open_session("peer", (endpoint,))
    assert endpoint in str(info.value)
    assert "api.zenoh.listen" in str(info.value)
