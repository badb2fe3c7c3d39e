"""How a browser reaches the dashboard: the printed URL's token traded for a session cookie, the
cookie as good as the bearer header, the origin guard as strict as before, and the settings of
``--dashboard`` (``api_settings``, ``dashboard_url``, ``api.dashboard``).

Against the real server on TCP 127.0.0.1 (raw bytes where a client library would add or fix a
header). Oracles: RFC 6265's ``Set-Cookie`` attributes, RFC 9110's 303 and ``Location``, the
Fetch standard's rule that a WebSocket handshake carries the page's ``Origin`` and cookies.
"""

from __future__ import annotations

import hashlib
import hmac
import re
import socket
import urllib.parse
from collections.abc import Iterator

import httpx
import pytest
import yaml
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect
from websockets.typing import Origin

from motiond.daemon.api import ApiServer
from motiond.daemon.api.auth import SessionCookies, session_cookie_name
from motiond.daemon.api.server import dashboard_url
from motiond.daemon.commands.run import api_settings
from motiond.daemon.rig_config import ApiConfig
from motiond.daemon.rig_loader import load_rig
from motiond.daemon.rigs import bundled_configs
from motiond.daemon.service import EStop
from tests.daemon.test_api_support import TOKEN, FakeRig, serving

EVIL_LOCAL = "http://127.0.0.1:9"  # another server on this machine: same site, other origin


@pytest.fixture
def rig() -> FakeRig:
    return FakeRig()


@pytest.fixture
def server(rig: FakeRig) -> Iterator[ApiServer]:
    with serving(rig, host="127.0.0.1", port=0, token=TOKEN) as srv:
        yield srv


def base(server: ApiServer) -> str:
    assert server.tcp_address is not None
    host, port = server.tcp_address
    return f"http://{host}:{port}"


def port_of(server: ApiServer) -> int:
    assert server.tcp_address is not None
    return server.tcp_address[1]


def exchange(server: ApiServer, target: str) -> httpx.Response:
    """``GET target`` (path and query, sent as is) without following the redirect."""
    with httpx.Client(base_url=base(server), follow_redirects=False) as c:
        return c.get(target)


def cookie_of(answer: httpx.Response) -> tuple[str, str, list[str]]:
    """(name, value, attributes lower case) of the answer's one ``Set-Cookie``."""
    headers = answer.headers.get_list("set-cookie")
    assert len(headers) == 1, headers
    first, *attributes = (part.strip() for part in headers[0].split(";"))
    name, _, value = first.partition("=")
    return name, value, [a.lower() for a in attributes]


def test_the_token_in_the_url_becomes_an_http_only_strict_cookie_and_leaves_the_url(
    server: ApiServer,
) -> None:
    answer = exchange(server, f"/v1/info?a=1&token={TOKEN}&b=x%20y")
    assert answer.status_code == 303
    assert answer.headers["location"] == "/v1/info?a=1&b=x%20y"  # same place, token gone
    assert TOKEN not in answer.headers["location"]
    assert answer.headers["cache-control"] == "no-store"
    assert answer.headers["referrer-policy"] == "no-referrer"
    name, value, attributes = cookie_of(answer)
    assert name == f"motiond-session-{port_of(server)}"
    assert sorted(attributes) == ["httponly", "path=/", "samesite=strict"]
    assert TOKEN not in value  # the cookie is not the token
    alone = exchange(server, f"/dashboard/?token={TOKEN}")
    assert alone.headers["location"] == "/dashboard/"


def test_the_cookie_is_as_good_as_the_bearer_header(server: ApiServer, rig: FakeRig) -> None:
    name, value, _ = cookie_of(exchange(server, f"/v1/info?token={TOKEN}"))
    host, port = server.tcp_address or ("", 0)
    with httpx.Client(base_url=base(server), headers={"Cookie": f"other=1; {name}={value}"}) as c:
        assert c.get("/v1/info").json()["name"] == "testrig"
        # The page's own POST: its Origin is the daemon's own, JSON.
        acted = c.post("/v1/estop", json={}, headers={"Origin": f"http://{host}:{port}"})
        assert acted.status_code == 200, acted.text
    assert [type(cmd) for cmd in rig.commands] == [EStop]
    # The WebSocket handshake carries the cookie (no header a page could not send).
    with connect(
        f"ws://{host}:{port}/v1/stream/telemetry",
        additional_headers={"Cookie": f"{name}={value}"},
        origin=Origin(f"http://{host}:{port}"),
        open_timeout=10,
    ) as conn:
        assert '"telemetry"' in str(conn.recv(timeout=10))


def test_the_token_is_not_used_up_and_each_browser_gets_its_own_cookie(
    server: ApiServer,
) -> None:
    first = cookie_of(exchange(server, f"/dashboard/?token={TOKEN}"))[1]
    second = cookie_of(exchange(server, f"/dashboard/?token={TOKEN}"))[1]
    assert first != second
    name = session_cookie_name(port_of(server))
    for value in (first, second):
        with httpx.Client(base_url=base(server), headers={"Cookie": f"{name}={value}"}) as c:
            assert c.get("/v1/info").status_code == 200


@pytest.mark.parametrize(
    "cookie",
    [
        "forged",  # not a session value at all
        "0" * 32 + "." + "0" * 64,  # the right shape, a wrong signature
        "SIGNED-BY-ANOTHER-RUN",  # a cookie of an earlier run of the daemon (another key)
        "OTHER-PORT",  # a valid value under another daemon's cookie name
    ],
)
def test_a_forged_stale_or_foreign_cookie_is_refused(
    server: ApiServer, rig: FakeRig, cookie: str
) -> None:
    name = session_cookie_name(port_of(server))
    if cookie == "SIGNED-BY-ANOTHER-RUN":
        header = f"{name}={SessionCookies().issue()}"
    elif cookie == "OTHER-PORT":
        value = cookie_of(exchange(server, f"/v1/info?token={TOKEN}"))[1]
        header = f"{session_cookie_name(port_of(server) + 1)}={value}"
    else:
        header = f"{name}={cookie}"
    with httpx.Client(base_url=base(server), headers={"Cookie": header}) as c:
        assert c.get("/v1/info").status_code == 401
        assert c.post("/v1/estop", json={}).status_code == 401
    assert rig.commands == []


def test_session_values_are_signed_nonces() -> None:
    key = b"k" * 32
    value = SessionCookies(key).issue()
    nonce, _, mac = value.partition(".")
    # Oracle: HMAC-SHA256 from the standard library, computed here.
    assert mac == hmac.new(key, nonce.encode(), hashlib.sha256).hexdigest()
    assert re.fullmatch(r"[0-9a-f]{32}", nonce)
    assert SessionCookies(key).valid(value.encode())
    assert not SessionCookies(b"j" * 32).valid(value.encode())
    tampered = value[:-1] + ("1" if value[-1] == "0" else "0")
    assert not SessionCookies(key).valid(tampered.encode())
    assert not SessionCookies(key).valid(nonce.encode())  # no signature


def test_a_wrong_token_in_the_url_is_a_401_and_sets_nothing(server: ApiServer) -> None:
    answer = exchange(server, "/dashboard/?token=" + "x" * len(TOKEN))
    assert answer.status_code == 401
    assert "wrong token in the URL" in answer.json()["reason"]
    assert "set-cookie" not in answer.headers


def test_the_redirect_never_leaves_the_daemon(server: ApiServer) -> None:
    # A path starting with // would be a network-path reference: the browser would go there.
    host, port = server.tcp_address or ("", 0)
    with socket.create_connection((host, port), timeout=10) as s:
        request = f"GET //evil.example/x?token={TOKEN} HTTP/1.1\r\nHost: {host}:{port}\r\n"
        s.sendall((request + "Connection: close\r\n\r\n").encode())
        head = b""
        while b"\r\n\r\n" not in head:
            chunk = s.recv(4096)
            assert chunk, head
            head += chunk
    lines = head.decode("latin-1").split("\r\n")
    assert lines[0].split()[1] == "303"
    headers = {k.lower(): v.strip() for k, _, v in (line.partition(":") for line in lines[1:])}
    location = headers["location"]
    assert location == "/evil.example/x"
    assert urllib.parse.urlsplit(location).netloc == ""


def test_a_token_in_the_url_of_a_post_is_no_credential(server: ApiServer, rig: FakeRig) -> None:
    with httpx.Client(base_url=base(server)) as c:
        assert c.post(f"/v1/estop?token={TOKEN}", json={}).status_code == 401
    assert rig.commands == []


def test_the_cookie_does_not_let_another_origin_act(server: ApiServer, rig: FakeRig) -> None:
    # Cookies are per host, not per port: a page of another server on 127.0.0.1 is same-site,
    # so SameSite=Strict sends the cookie with its requests. The origin guard refuses them.
    name, value, _ = cookie_of(exchange(server, f"/v1/info?token={TOKEN}"))
    jar = {"Cookie": f"{name}={value}"}
    with httpx.Client(base_url=base(server), headers=jar) as c:
        for content_type in ("application/json", "text/plain"):
            answer = c.post(
                "/v1/estop",
                content=b"{}",
                headers={"Origin": EVIL_LOCAL, "Content-Type": content_type},
            )
            assert answer.status_code == 403
            assert answer.json()["error"] == "forbidden_origin"
    host, port = server.tcp_address or ("", 0)
    with pytest.raises(InvalidStatus, match="HTTP 403") as refused:
        connect(
            f"ws://{host}:{port}/v1/stream/telemetry",
            additional_headers=jar,
            origin=Origin(EVIL_LOCAL),
            open_timeout=10,
        )
    assert refused.value.response.status_code == 403
    assert rig.commands == []


# --- where the dashboard listens ----------------------------------------------------------------


def test_the_dashboard_listens_on_loopback_with_a_fresh_token_when_none_is_configured() -> None:
    api = ApiConfig(socket="/tmp/x.sock")
    one = api_settings("luxo", api, dashboard=True, environ={})
    two = api_settings("luxo", api, dashboard=True, environ={})
    assert (one.host, one.port) == ("127.0.0.1", 0)
    assert one.token is not None
    assert two.token is not None
    assert len(one.token) >= 40  # 32 random bytes
    assert one.token != two.token  # per run
    one.check()
    # Configured: the environment's token, the configured address (any address needs a token).
    env = {"MOTIOND_TOKEN": TOKEN}
    set_ = api_settings("luxo", ApiConfig(host="0.0.0.0", port=8765), dashboard=True, environ=env)
    assert (set_.host, set_.port, set_.token) == ("0.0.0.0", 8765, TOKEN)
    set_.check()


def test_without_the_dashboard_the_settings_are_the_configs() -> None:
    plain = api_settings("luxo", ApiConfig(socket="/tmp/x.sock"), dashboard=False, environ={})
    assert (plain.host, plain.port, plain.token) == (None, None, None)
    loop = api_settings("luxo", ApiConfig(host="127.0.0.1", port=0), dashboard=False, environ={})
    assert loop.token is None  # a loopback listener may go without, as before
    far = api_settings("luxo", ApiConfig(host="0.0.0.0", port=1), dashboard=False, environ={})
    with pytest.raises(ValueError, match="without a token"):
        far.check()


@pytest.mark.parametrize(
    ("host", "url"),
    [
        ("127.0.0.1", "http://127.0.0.1:8765/dashboard/?token=a%2Bb"),
        ("0.0.0.0", "http://127.0.0.1:8765/dashboard/?token=a%2Bb"),
        ("::", "http://[::1]:8765/dashboard/?token=a%2Bb"),
        ("::1", "http://[::1]:8765/dashboard/?token=a%2Bb"),
        ("robot.local", "http://robot.local:8765/dashboard/?token=a%2Bb"),
    ],
)
def test_dashboard_url(host: str, url: str) -> None:
    assert dashboard_url(host, 8765, "a+b") == url
    assert urllib.parse.parse_qs(urllib.parse.urlsplit(url).query) == {"token": ["a+b"]}


def test_api_dashboard_in_the_config() -> None:
    data = yaml.safe_load(bundled_configs()["luxo"].read_text(encoding="utf-8"))
    assert not load_rig(yaml.safe_dump(data)).api.dashboard
    data["api"] = {"dashboard": True}
    on = load_rig(yaml.safe_dump(data))
    assert on.api.dashboard
    assert on.api.host is None
    data["api"] = {"dashboard": "yes"}
    with pytest.raises(ValueError, match="dashboard"):
        load_rig(yaml.safe_dump(data))


def test_the_printed_url_opens_a_session(rig: FakeRig) -> None:
    settings = api_settings("testrig", ApiConfig(), dashboard=True, environ={})
    # A short socket path of the test's own (serving makes one), the dashboard's TCP listener.
    with serving(rig, host=settings.host, port=settings.port, token=settings.token) as srv:
        assert srv.tcp_address is not None
        assert settings.host is not None
        assert settings.token is not None
        url = dashboard_url(settings.host, srv.tcp_address[1], settings.token)
        with httpx.Client(follow_redirects=True) as browser:
            landed = browser.get(url.replace("/dashboard/", "/v1/info"))
            assert landed.status_code == 200
            assert landed.url.query == b""  # the token is no longer in the address
            assert browser.get(f"{base(srv)}/v1/info").status_code == 200  # the cookie
