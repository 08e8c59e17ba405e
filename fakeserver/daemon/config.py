"""What ``fakeserver serve`` is told (:class:`ServeConfig`) and the daemon's side of one
client (:class:`Runtime`)."""

from __future__ import annotations

import attrs
import trio

from sequences.cases.storage import Files

from ..core.options import RcssOptions, parse_rcss_options
from .udp import UdpSocket

__all__ = ["ServeConfig", "Runtime"]


@attrs.frozen
class ServeConfig:
    host: str = "127.0.0.1"
    port: int = 6000
    clock: str = "realtime"  # realtime | synch
    time_scale: float = 1.0
    case_log: str | None = None
    options: RcssOptions = attrs.Factory(lambda: parse_rcss_options([]))
    #: place inits at the side and unum of the observed player of the next queued sequence
    as_observed: bool = False
    #: (side, unum) for the first inits, in order (``--place l:7``); then rcssserver's order
    place: tuple[tuple[str, int], ...] = ()
    #: report a client after this many cycles in a row without a body command
    silence_report: int = 50
    #: cycles at time 0 before kick-off a new client is shown before a first sequence that
    #: opens mid-game (``fakeserver.core.sequencing.settle_for``)
    lead_in: int = 5
    seed: int = 0
    #: seconds before a cycle boundary at which the clock stops sleeping and yields instead
    #: (epoll wakes up to 1 ms late); 0 with a virtual clock
    spin: float = 0.0015
    #: synch mode: seconds to read the clients' sockets without yielding before waiting
    synch_spin: float = 0.0002
    #: realtime, a lone expert, recorded timing: lock the cycle phase to the expert's own
    #: timer (:mod:`fakeserver.core.phase`)
    phase_lock: bool = True
    #: relay each player's say to the others by rcssserver's hearing rules
    relay_say: bool = False
    #: problems held decoded and fully prepared before a cycle needs them (the fastest to
    #: present); a feed read while the queue holds this many or more is held as its JSON
    #: lines and prepared a few problems ahead of its step (about 2 KB a problem, not 13)
    prepared_problems: int = 10_000
    #: worker processes that read and compile what is fed (:mod:`.compiling`); 0: a thread
    #: of the daemon's own; None: no compiling (problems held decoded up to
    #: ``prepared_problems``, then as lines, and made ready in the loop)
    compile_workers: int | None = 0
    #: the file system the case log is written through (a faulty one in the tests)
    files: Files | None = None
    #: seconds between tries to write a case log that failed (no space, say)
    caselog_retry_s: float = 1.0
    #: a folder for the experts' game logs (:mod:`.gamelogs`), and their text version
    game_log: str | None = None
    game_log_version: int = 6
    #: TEAM:UNUM of the expert whose world the monitors are shown (None: the first)
    monitor_follow: tuple[str, int] | None = None

    @property
    def step_s(self) -> float:
        return self.options.server["simulator_step"] / 1000.0 / self.time_scale


@attrs.define
class Runtime:
    """The daemon's side of one client: its socket, its receive task, its bound logger."""

    client_id: int
    sock: UdpSocket
    log: object
    #: the client's address, the one its socket is connected to (the kernel gives the
    #: socket only what comes from there)
    addr: tuple[str, int]
    #: a monitor's port, not a player's
    monitor: bool = False
    scope: trio.CancelScope | None = None
    closed: bool = False
