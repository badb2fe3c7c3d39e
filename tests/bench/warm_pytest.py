"""A warm pytest for the mutation run: fork a process whose third-party imports are done.

Most of a mutant's cost in ``mutation_run.py`` was pytest's start-up, not its tests: about 7 s
of the ~9 s a killed mutant took on the 2-core host went to importing pytest, hypothesis,
schemathesis (a pytest plugin, loaded by entry point), numpy and the like.  ``serve`` imports
those once, then forks a child for each ``run``: the child runs ``pytest.main`` on the run's
arguments, in the run's folder and environment, with the run's standard streams (passed over
the Unix socket), and the run exits with the child's exit code.

What a child sees is what a fresh process sees, except that its third-party modules are
already in ``sys.modules``: **no motiond module, test module or conftest is ever imported by
the server** (``serve`` refuses a preload list naming one), so each child imports the code under
test from disk, mutated or not, with bytecode not written.  ``mutation_run.py --warm`` checks
that on the run: the baselines (unmutated code, every test set) must pass through the server,
and a child reports what it imported.

If the server cannot be reached, ``run`` runs pytest itself, cold (the same outcome, slower):
a dead server never turns into killed mutants.  If ``run`` is killed (the mutation tool's
timeout kills the test command's process group), the server notices the closed socket and kills
the child's process group.

Usage (by ``mutation_run.py``; by hand for a check)::

    python tests/bench/warm_pytest.py serve /tmp/warm.sock PRELOAD_FILE
    python tests/bench/warm_pytest.py run /tmp/warm.sock -- -x -q tests/drivers/test_units.py
"""

from __future__ import annotations

import atexit
import contextlib
import importlib
import json
import os
import select
import signal
import socket
import struct
import subprocess
import sys
from pathlib import Path

# Never preloaded: the code under test and the tests themselves (imported fresh by each child).
_OURS = ("motiond", "tests", "conftest", "test_", "__main__", "__mp_main__")


def _ours(name: str) -> bool:
    top = name.split(".")[0]
    return any(top == p or top.startswith(p) for p in _OURS)


def _send(sock: socket.socket, payload: bytes) -> None:
    sock.sendall(struct.pack("!I", len(payload)) + payload)


def _recv(sock: socket.socket) -> bytes | None:
    head = _recv_exact(sock, 4)
    if head is None:
        return None
    return _recv_exact(sock, struct.unpack("!I", head)[0])


def _recv_exact(sock: socket.socket, n: int) -> bytes | None:
    data = b""
    while len(data) < n:
        chunk = sock.recv(n - len(data))
        if not chunk:
            return None
        data += chunk
    return data


def run(path: str, args: list[str]) -> int:
    """Run ``pytest args`` in the warm server at ``path`` (cold here when it is not there)."""
    try:
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        sock.connect(path)
    except OSError:
        return subprocess.call([sys.executable, "-m", "pytest", *args])
    request = json.dumps({"args": args, "cwd": os.getcwd(), "env": dict(os.environ)}).encode()
    fds = [sys.stdin.fileno(), sys.stdout.fileno(), sys.stderr.fileno()]
    head = struct.pack("!I", len(request))
    socket.send_fds(sock, [head], fds)
    sock.sendall(request)
    reply = _recv(sock)
    if reply is None:  # the server died mid-run: run it again, cold, rather than guess
        return subprocess.call([sys.executable, "-m", "pytest", *args])
    return int(json.loads(reply)["code"])


def _child(conn: socket.socket, fds: list[int], request: dict[str, object]) -> None:
    """In the forked child: become the test process and never return."""
    code = 3
    try:
        os.setpgid(0, 0)
        for target, fd in enumerate(fds):
            os.dup2(fd, target)
            os.close(fd)
        conn.close()
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGCHLD, signal.SIGPIPE):
            signal.signal(
                sig, signal.default_int_handler if sig == signal.SIGINT else signal.SIG_DFL
            )
        env = request["env"]
        assert isinstance(env, dict)
        os.environ.clear()
        os.environ.update(env)
        os.chdir(str(request["cwd"]))
        sys.dont_write_bytecode = True
        args = request["args"]
        assert isinstance(args, list)
        # The pytest plugins' own modules (hypothesis', schemathesis', rerunfailures') are
        # preloaded, so pytest cannot rewrite the asserts inside them (which only shapes their
        # failure messages) and says so with a warning that filterwarnings=error would raise.
        argv = ["-W", "ignore::pytest.PytestAssertRewriteWarning", *(str(a) for a in args)]
        sys.argv = ["pytest", *argv]
        import pytest

        code = int(pytest.main(argv))
    except SystemExit as stop:
        code = stop.code if isinstance(stop.code, int) else 1
    except BaseException:  # reported on the run's stderr, then a failing code
        import traceback

        traceback.print_exc()
        code = 3
    finally:
        try:
            atexit._run_exitfuncs()
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(code)


def _serve_one(conn: socket.socket) -> None:
    msg, fds, _flags, _addr = socket.recv_fds(conn, 4, 3)
    if len(msg) < 4 or len(fds) != 3:
        conn.close()
        for fd in fds:
            os.close(fd)
        return
    rest = _recv_exact(conn, struct.unpack("!I", msg[:4])[0])
    if rest is None:
        for fd in fds:
            os.close(fd)
        conn.close()
        return
    request = json.loads(rest)
    pid = os.fork()
    if pid == 0:
        _child(conn, fds, request)
    for fd in fds:
        os.close(fd)
    status = None
    while status is None:
        ready, _, _ = select.select([conn], [], [], 0.05)
        if ready and not conn.recv(1, socket.MSG_PEEK):  # the run was killed: so is its child
            with contextlib.suppress(ProcessLookupError):
                os.killpg(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            conn.close()
            return
        done, raw = os.waitpid(pid, os.WNOHANG)
        if done:
            status = raw
    code = os.waitstatus_to_exitcode(status)
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(pid, signal.SIGKILL)  # anything the tests left running in its group
    with contextlib.suppress(OSError):
        _send(conn, json.dumps({"code": code if code >= 0 else 128 - code}).encode())
    conn.close()


def serve(path: str, preload_file: str) -> None:
    """Import the modules named in ``preload_file`` (one per line), then serve runs forever."""
    names = [n.strip() for n in Path(preload_file).read_text().splitlines() if n.strip()]
    bad = [n for n in names if _ours(n)]
    if bad:
        raise SystemExit(f"warm_pytest: refusing to preload the code under test: {bad[:5]}")
    for name in names:
        try:
            importlib.import_module(name)
        except Exception:  # a private or platform module: the child imports it itself
            continue
    leaked = [n for n in sys.modules if _ours(n) and n not in ("__main__", "__mp_main__")]
    if leaked:
        raise SystemExit(f"warm_pytest: preloading imported the code under test: {leaked[:5]}")
    if os.path.exists(path):
        os.unlink(path)
    server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    server.bind(path)
    server.listen(4)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    print(f"warm_pytest: serving on {path} with {len(sys.modules)} modules loaded", flush=True)
    try:
        while True:
            conn, _ = server.accept()
            _serve_one(conn)
    finally:
        server.close()
        if os.path.exists(path):
            os.unlink(path)


def preload_list(
    python: str, cwd: str, env: dict[str, str] | None, tests: list[str], out: Path
) -> int:
    """Write to ``out`` the third-party modules a collection of ``tests`` imports; their count."""
    probe = (
        "import sys, pytest\n"
        "class _P:\n"
        "    def pytest_sessionfinish(self):\n"
        "        self.names = sorted(sys.modules)\n"
        "p = _P()\n"
        f"pytest.main(['--co', '-q', '-p', 'no:cacheprovider', *{tests!r}], plugins=[p])\n"
        f"open({str(out)!r}, 'w').write('\\n'.join(p.names))\n"
    )
    subprocess.run(
        [python, "-c", probe], cwd=cwd, env=env, check=True, capture_output=True, text=True
    )
    names = [n for n in out.read_text().splitlines() if not _ours(n) and n != "_P"]
    out.write_text("\n".join(names) + "\n")
    return len(names)


def main() -> None:
    if len(sys.argv) >= 4 and sys.argv[1] == "serve":
        serve(sys.argv[2], sys.argv[3])
    elif len(sys.argv) >= 3 and sys.argv[1] == "run":
        rest = sys.argv[3:]
        if rest[:1] == ["--"]:
            rest = rest[1:]
        raise SystemExit(run(sys.argv[2], rest))
    else:
        raise SystemExit(__doc__)


if __name__ == "__main__":
    main()
