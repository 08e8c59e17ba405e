"""The control socket: JSON lines over a Unix socket that only the daemon's user can open
(by default ``$XDG_RUNTIME_DIR/rcss-fakeserver/PORT.sock``, else
``/tmp/rcss-fakeserver-UID/PORT.sock``, PORT the daemon's UDP port: :func:`default_control_path`),
or over TCP on request (``--control-port``, 127.0.0.1 unless ``--control-host``).

One request a line, one reply a line (``docs/control.md``)::

    {"op": "feed", "path": "seq.jsonl", "to": "TeamA:7"}      -> {"ok": true, "fed": [...]}
    {"op": "follow", "to": "TeamA:7"}                         the monitors' expert (null: the first)
    {"op": "feed", "sequence": ["{...header...}", "{...}"]}     (inline lines; "source": a name)
    {"op": "feed", "compiled": "camp/sequences.compiled"}      (a compiled file, taken whole)
    {"op": "place", "at": ["l:7", "l:7"]}                      the next inits' places, in order
    {"op": "status"}                                            -> clients, feeds, counters
    {"op": "status", "feeds": "counts"}                         (feeds counted by state)
    {"op": "wait", "sequence": "seq-1", "timeout": 30}         -> when done (or timed out)
    {"op": "wait", "timeout": 1, "feeds": "none"}               (every feed; no summaries back)
    {"op": "pause"} / {"op": "resume"} / {"op": "shutdown"}

A bad request gets ``{"ok": false, "error": "..."}`` naming what is wrong, and changes
nothing; a bad sequence file's error names the file, line and field.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import socket
import stat

import structlog
import trio

from sequences.cases.seqfile import SequenceFileError, read_sequence_text, read_sequences
from sequences.cases.storage import describe_error

from ..core.compiled import read_compiled
from ..core.feeding import PREPARE_AHEAD, prepare_feeds

__all__ = [
    "serve_control",
    "open_control_listeners",
    "default_control_path",
    "DEFAULT_CONTROL_PORT",
    "ControlClient",
    "handle_request",
    "parse_to",
    "parse_place",
]

log = structlog.get_logger("fakeserver.control")
MAX_LINE = 64 * 1024 * 1024
#: seconds a control connection may stay silent between requests
IDLE_TIMEOUT = 600.0
#: the longest wait a request may ask for, in seconds (a week)
MAX_WAIT = 7 * 24 * 3600.0


def parse_to(text) -> tuple[str, int] | None:
    if text is None:
        return None
    if not isinstance(text, str) or ":" not in text:
        raise ValueError(f'"to" must be "TEAM:UNUM", got {json.dumps(text)}')
    team, _, unum = text.rpartition(":")
    if not team or not unum.isdigit() or not 1 <= int(unum) <= 11:
        raise ValueError(f'"to" must be "TEAM:UNUM" with UNUM 1..11, got {json.dumps(text)}')
    return team, int(unum)


def parse_place(text) -> tuple[str, int]:
    """``"l:7"`` as ("l", 7); ValueError naming what is wrong."""
    side, _, unum = text.partition(":") if isinstance(text, str) else ("", "", "")
    if side not in ("l", "r") or not unum.isdigit() or not 1 <= int(unum) <= 11:
        raise ValueError(f'a place is "SIDE:UNUM" with SIDE l or r and UNUM 1..11, got {json.dumps(text)}')
    return side, int(unum)


async def handle_request(server, req) -> dict:
    """One control request against a running :class:`FakeServer`."""
    if not isinstance(req, dict):
        return {"ok": False, "error": 'a request is a JSON object with an "op"'}
    op = req.get("op")
    if op == "status":
        feeds = req.get("feeds", "all")
        if feeds not in ("all", "counts"):
            return {"ok": False, "error": f'"feeds" must be "all" or "counts", got {json.dumps(feeds)}'}
        return server.status(feeds)
    if op == "follow":
        try:
            target = parse_to(req.get("to"))
        except ValueError as exc:
            return {"ok": False, "error": str(exc).replace('"to"', '"to" of follow')}
        connected = server.core.follow(target)
        return {
            "ok": True,
            "follow": None if target is None else f"{target[0]}:{target[1]}",
            "connected": connected,
        }
    if op == "place":
        at = req.get("at")
        if not isinstance(at, list) or not at:
            return {"ok": False, "error": '"at" of place must be a list of "SIDE:UNUM" such as ["l:7"]'}
        try:
            places = [parse_place(p) for p in at]
            left = server.core.expect(places)
        except ValueError as exc:
            return {"ok": False, "error": str(exc)}
        return {"ok": True, "expected": [f"{s}:{u}" for s, u in left]}
    if op == "feed":
        return await _feed(server, req)
    if op == "wait":
        return await _wait(server, req)
    if op == "pause":
        server.pause()
        return {"ok": True, "paused": True}
    if op == "resume":
        server.resume()
        return {"ok": True, "paused": False}
    if op == "shutdown":
        return {"ok": True, "shutdown": True}
    return {
        "ok": False,
        "error": f"unknown op {json.dumps(op)} (feed, place, follow, status, wait, pause, resume, shutdown)",
    }


async def _read_feed(server, req) -> tuple[list, str, tuple | None, int]:
    """A feed request's sequences (read and checked on a worker thread), source, addressee
    and hold; ValueError (or SequenceFileError) names what is wrong."""
    to = parse_to(req.get("to"))
    hold = req.get("hold", 1)
    if isinstance(hold, bool) or not isinstance(hold, int) or not 1 <= hold <= 100:
        raise ValueError(f'"hold" must be a whole number of cycles 1..100, got {json.dumps(hold)}')
    given = [k for k in ("path", "sequence", "compiled") if k in req]
    if len(given) > 1:
        raise ValueError(f'give one of "path", "sequence" and "compiled", not {" and ".join(json.dumps(k) for k in given)}')
    if "compiled" in req:
        # a compiled file (a campaign's, fakeserver.core.compiled): taken whole, checked as
        # it is read, off the loop's thread
        path = req["compiled"]
        if not isinstance(path, str) or "\0" in path:
            raise ValueError('"compiled" must be a file name (a string without NUL)')
        sequences = await trio.to_thread.run_sync(read_compiled, path)
        return sequences, path, to, hold
    # past the problems held decoded, sequences are held as their lines (docs/serve.md):
    # the first sequences of a file up to the budget decoded, the rest as lines
    compact = max(0, server.config.prepared_problems - server.core.held_prepared())
    compiler = server.compiler
    versions = server.core.live_versions()
    if "path" in req:
        if not isinstance(req["path"], str) or "\0" in req["path"]:
            raise ValueError('"path" must be a file name (a string without NUL)')
        if compiler is not None:
            path = req["path"]
            sequences = await compiler.read(path=path, source=path, versions=versions)
        else:
            sequences = await trio.to_thread.run_sync(lambda: read_sequences(req["path"], compact))
        return sequences, req["path"], to, hold
    if "sequence" in req:
        lines = req["sequence"]
        if isinstance(lines, list) and all(isinstance(x, (str, dict)) for x in lines):
            text = "\n".join(x if isinstance(x, str) else json.dumps(x) for x in lines)
        elif isinstance(lines, str):
            text = lines
        else:
            raise ValueError('"sequence" must be the file\'s lines (strings or objects)')
        source = req.get("source", "<inline>")  # the file the lines came from, for errors
        if not isinstance(source, str) or "\0" in source or len(source) > 4096:
            raise ValueError('"source" must name where the lines came from (a string without NUL)')
        if compiler is not None:
            sequences = await compiler.read(text=text, source=source, versions=versions)
        else:
            sequences = await trio.to_thread.run_sync(lambda: read_sequence_text(text, source, compact))
        return sequences, "inline", to, hold
    raise ValueError('feed needs "path", "sequence" or "compiled"')


async def _feed(server, req) -> dict:
    try:
        sequences, source, to, hold = await _read_feed(server, req)
    except (SequenceFileError, ValueError) as exc:
        return {"ok": False, "error": str(exc)}
    feeds = [server.core.new_feed(seq, source, to, hold) for seq in sequences]
    # what each problem needs on the wire, built now rather than in its cycle (the
    # versions asked of the core here: the thread touches no state of the loop's, only
    # the feeds not queued yet); a feed held as lines only for its first problems
    versions = [server.core.versions_for(f) for f in feeds]
    await trio.to_thread.run_sync(prepare_feeds, feeds, versions, PREPARE_AHEAD)
    fed = server.enqueue(feeds)
    for f in fed:
        log.info("fed", sequence=f["sequence"], problems=f["problems"], to=f["to"], source=source)
    return {"ok": True, "fed": fed}


async def _wait(server, req) -> dict:
    seq = req.get("sequence")
    timeout = req.get("timeout")
    if seq is not None and not isinstance(seq, str):
        return {"ok": False, "error": '"sequence" must be a sequence id'}
    if timeout is not None and (
        isinstance(timeout, bool)
        or not isinstance(timeout, (int, float))
        or not 0 <= timeout <= MAX_WAIT  # NaN fails too
    ):
        return {"ok": False, "error": f'"timeout" must be a number of seconds from 0 to {MAX_WAIT:g}'}
    feeds = req.get("feeds", "all")
    if feeds not in ("all", "none"):
        return {"ok": False, "error": f'"feeds" of wait must be "all" or "none", got {json.dumps(feeds)}'}
    return await server.wait(seq, timeout, summaries=feeds == "all")


async def _connection(server, stream: trio.abc.Stream) -> None:
    """One client of the control socket: a request a line, a reply a line. The buffer is
    searched only where new bytes came (linear in the input); a line longer than
    ``MAX_LINE`` gets an error reply and the connection closed; a connection that sends
    nothing for ``IDLE_TIMEOUT`` seconds while no request of it runs is closed."""
    buf = bytearray()
    scanned = 0  # bytes of buf known to hold no newline
    async with stream:
        while True:
            with trio.move_on_after(IDLE_TIMEOUT) as idle:
                try:
                    chunk = await stream.receive_some(65536)
                except (trio.BrokenResourceError, trio.ClosedResourceError):
                    return
            if idle.cancelled_caught or not chunk:
                return
            buf += chunk
            while True:
                nl = buf.find(b"\n", scanned)
                if nl < 0:
                    scanned = len(buf)
                    break
                line = bytes(buf[:nl])
                del buf[: nl + 1]
                scanned = 0
                if not line.strip():
                    continue
                reply = await _reply(server, line)
                try:
                    await stream.send_all((json.dumps(reply) + "\n").encode())
                except (trio.BrokenResourceError, trio.ClosedResourceError):
                    return
                if reply.get("shutdown"):
                    server.shutdown()
                    return
            if len(buf) > MAX_LINE:
                with contextlib.suppress(trio.BrokenResourceError, trio.ClosedResourceError):
                    await stream.send_all(
                        b'{"ok": false, "error": "request line too long (at most %d bytes)"}\n'
                        % MAX_LINE
                    )
                return


async def _reply(server, line: bytes) -> dict:
    try:
        req = json.loads(line)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        return {"ok": False, "error": f"not a JSON line: {exc}"}
    try:
        return await handle_request(server, req)
    except Exception as exc:  # one bad request ends that request only
        op = str(req.get("op"))[:40] if isinstance(req, dict) else None
        log.exception("control request failed", op=op)
        return {"ok": False, "error": f"the request failed: {exc!r}"[:500]}


#: the control socket's TCP port when TCP is asked for without a port
DEFAULT_CONTROL_PORT = 6010


def default_control_path(udp_port: int, env=None) -> str:
    """Where the daemon whose UDP port is ``udp_port`` has its control socket unless told
    otherwise: in the user's runtime folder (``$XDG_RUNTIME_DIR``, which only the user can
    enter) or else in a folder of the user's own under ``/tmp``; the daemon makes the folder
    (mode 0700) and the socket (mode 0600). Short, so that it stays within the 107 bytes a
    Unix socket's path may have."""
    env = os.environ if env is None else env
    runtime = env.get("XDG_RUNTIME_DIR")
    if runtime and os.path.isdir(runtime):
        folder = os.path.join(runtime, "rcss-fakeserver")
    else:
        folder = os.path.join("/tmp", f"rcss-fakeserver-{os.getuid()}")
    return os.path.join(folder, f"{udp_port}.sock")


def _own_folder(path: str) -> None:
    """The folder of the default control socket, made if need be (mode 0700); one that is
    not the user's, or that others may enter, is refused (OSError naming it)."""
    folder = os.path.dirname(path)
    with contextlib.suppress(FileExistsError):
        os.mkdir(folder, 0o700)
    st = os.lstat(folder)
    if not stat.S_ISDIR(st.st_mode) or st.st_uid != os.getuid() or st.st_mode & 0o077:
        raise OSError(
            errno.EPERM,
            f"cannot bind the control socket {path}: its folder {folder} is not a folder of "
            f"this user's that only it may enter (mode 0700); remove it, or give --control-unix",
        )


async def open_control_listeners(
    host: str | None = None, port: int | None = None, unix: str | None = None, *, own_folder: bool = False
) -> list:
    """The control socket's listeners, bound: a Unix socket at ``unix`` (mode 0600: only
    this user may connect; ``own_folder``: the default path, whose folder is made mode
    0700), or TCP at ``host``:``port`` (127.0.0.1, :data:`DEFAULT_CONTROL_PORT`). An
    address in use, or anything but a stale socket at ``unix``, is an OSError that says
    which."""
    if unix:
        if own_folder:
            _own_folder(unix)
        _clear_stale_socket(unix)
        sock = trio.socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        old = os.umask(0o177)  # made 0600: there is no moment at which others may connect
        try:
            await sock.bind(unix)
        except OSError as exc:
            sock.close()
            raise OSError(exc.errno, f"cannot bind the control socket {unix}: {describe_error(exc)}") from None
        finally:
            os.umask(old)
        os.chmod(unix, 0o600)
        sock.listen()
        return [trio.SocketListener(sock)]
    host = "127.0.0.1" if host is None else host
    port = DEFAULT_CONTROL_PORT if port is None else port
    try:
        return await trio.open_tcp_listeners(port, host=host)
    except OSError as exc:
        raise OSError(
            exc.errno,
            f"cannot listen on the control socket TCP {host}:{port}: {describe_error(exc)}"
            + (" (another fakeserver running? --control-port picks another)" if exc.errno == errno.EADDRINUSE else ""),
        ) from None


async def serve_control(
    server,
    host: str | None = None,
    port: int | None = None,
    unix: str | None = None,
    *,
    listeners: list | None = None,
    task_status=trio.TASK_STATUS_IGNORED,
) -> None:
    """Answer the control socket's requests (on ``listeners`` if already bound)."""

    async def handler(stream):
        await _connection(server, stream)

    if listeners is None:
        listeners = await open_control_listeners(host, port, unix)
    bound = listeners[0].socket.getsockname()
    is_unix = listeners[0].socket.family == socket.AF_UNIX
    log.info("control socket", address=bound if is_unix else f"{bound[0]}:{bound[1]}")
    task_status.started(bound if is_unix else bound[1])
    await trio.serve_listeners(handler, listeners)


def _clear_stale_socket(path: str) -> None:
    """Remove a Unix socket a daemon that died left at ``path``; refuse to touch anything
    else there (a regular file, a folder), or a socket a running daemon still answers on."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return
    if not stat.S_ISSOCK(st.st_mode):
        raise OSError(
            errno.EEXIST, f"cannot bind the control socket {path}: something that is not a socket is there (left alone)"
        )
    probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        probe.settimeout(1.0)
        probe.connect(path)
    except OSError:
        os.unlink(path)  # nobody answers: stale
        return
    finally:
        probe.close()
    raise OSError(errno.EADDRINUSE, f"cannot bind the control socket {path}: a server answers on it")


class ControlClient:
    """A blocking client for the control socket (the CLI and the tests use it)."""

    def __init__(
        self,
        host: str | None = "127.0.0.1",
        port: int | None = DEFAULT_CONTROL_PORT,
        unix: str | None = None,
        timeout: float = 10.0,
    ) -> None:
        host = "127.0.0.1" if host is None else host
        port = DEFAULT_CONTROL_PORT if port is None else port
        if unix:
            self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            self.sock.settimeout(timeout)
            self.sock.connect(unix)
        else:
            self.sock = socket.create_connection((host, port), timeout=timeout)
        self.file = self.sock.makefile("rwb")

    def request(self, req: dict, timeout: float | None | object = ...) -> dict:
        """Send a request and read its reply. ``timeout``: seconds to wait for the reply
        (None: as long as it takes; left out: the connection's timeout). Raises
        ``TimeoutError`` or ``OSError``."""
        if timeout is not ...:
            self.sock.settimeout(timeout)
        self.file.write((json.dumps(req) + "\n").encode())
        self.file.flush()
        line = self.file.readline()
        if not line:
            raise ConnectionError("the control socket closed the connection")
        return json.loads(line)

    def close(self) -> None:
        self.file.close()
        self.sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
