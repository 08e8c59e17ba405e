"""The server's logic without sockets or clocks: datagrams in, datagrams out.

The trio daemon (:mod:`fakeserver.server`) is a thin shell around :class:`ServerCore`: it
hands every datagram it receives, with the sender's address and the port it came to, to the
core, and sends what the core returns. Tests drive the same core with plain calls.

What the core decides (``PROTOCOL_NOTES.md`` sections 1-5):

* a datagram to the init port from an unknown address is an init, a reconnect, a monitor
  init or garbage: the codec parses it, the :class:`Roster` places it, and the reply goes out
  from the client's new dedicated port (errors from the init port);
* a datagram to the init port from a known client: version 8+ gets
  ``(error only_init_allowed_on_init_port)`` from its dedicated port and nothing runs; below 8
  it runs as if sent to the dedicated port;
* a datagram to a dedicated port from anyone but its client is dropped (the real server's
  socket is connected);
* a client's commands run through its :class:`PlayerSession`.
"""

from __future__ import annotations

from collections.abc import Callable

import attrs

from ..protocol import (
    ChangePlayerType,
    Init,
    InitReply,
    MonitorInit,
    Ok,
    PlayerDatagram,
    PlayerParamMessage,
    PlayerType,
    PlayerTypeMessage,
    Reconnect,
    ReconnectReply,
    RemoteProtocolError,
    ServerConnection,
    ServerParamMessage,
    format_server_message,
    frame,
    parse_init_port,
)
from ..protocol.events import Error
from ._hetero import HETERO_TYPES
from .options import RcssOptions, parse_rcss_options
from .roster import Roster, Slot
from .session import CycleContext, Handled, PlayerSession, SessionState

__all__ = ["Address", "Send", "Opened", "Closed", "Client", "ServerCore"]

Address = tuple[str, int]
ERR_ONLY_INIT = Error("only_init_allowed_on_init_port")


@attrs.frozen
class Send:
    """Send ``data`` to ``addr``; from the init port when ``client`` is None, else from that
    client's dedicated port."""

    client: int | None
    addr: Address
    data: bytes


@attrs.frozen
class Opened:
    """A client got a (new) dedicated port: the shell binds a socket for it *before* sending
    the Sends that follow."""

    client: int
    addr: Address
    slot: Slot


@attrs.frozen
class Closed:
    """The client's dedicated port is closed (bye); later datagrams to it get nothing."""

    client: int


@attrs.define
class Client:
    id: int
    addr: Address
    slot: Slot
    conn: ServerConnection
    session: PlayerSession
    #: replies to send right after the next sense_body (v8+ own hear)
    after_sense_body: list = attrs.Factory(list)
    #: the play mode this client is in (each client is shown its own problems)
    play_mode: str = "before_kick_off"
    #: the distance of the ball in the problem shown this cycle (None: not seen)
    ball_dist: float | None = None
    #: the last context made for this client, and what it was made of
    _context: tuple = (None, None)


def default_player_types(n: int) -> list[PlayerType]:
    """Player types 0..n-1: the default type, then the heterogeneous types of a real
    rcssserver 19 start (recorded in ``_hetero.py``; rcssserver draws them at random per start,
    so any fixed draw is as real as another and keeps runs reproducible)."""
    types = [PlayerType.default(0)]
    for i in range(1, n):
        values = HETERO_TYPES[(i - 1) % len(HETERO_TYPES)]
        types.append(PlayerType((i, *values[1:])))
    return types


@attrs.define
class ServerCore:
    options: RcssOptions = attrs.Factory(lambda: parse_rcss_options([]))
    roster: Roster = attrs.Factory(Roster)
    clients: dict[int, Client] = attrs.Factory(dict)
    play_mode: str = "before_kick_off"
    time: int = 0
    #: the operator's choice of side and unum for the next init, by team (None: rcssserver's)
    placement: Callable[[Init], tuple[str | None, int | None]] | None = None
    player_types: list[PlayerType] = attrs.Factory(list)
    #: the last datagram a session handled, and its outcome (for the case log)
    last_datagram: PlayerDatagram | None = None
    last_handled: Handled | None = None
    _next_id: int = 1

    def __attrs_post_init__(self) -> None:
        if not self.player_types:
            self.player_types = default_player_types(self.options.player["player_types"])

    # -- lookup ---------------------------------------------------------------------------

    def client_at(self, addr: Address) -> Client | None:
        for c in self.clients.values():
            if c.addr == addr and c.session.state is not SessionState.GONE:
                return c
        return None

    def context(self, client: Client) -> CycleContext:
        """What the client's session needs to know of this cycle (made once a cycle: the
        time, the client's play mode and ball decide it, the options are fixed)."""
        key = (self.time, client.play_mode, client.ball_dist)
        made, ctx = client._context
        if made == key:
            return ctx
        sp = self.options.server
        ctx = CycleContext(
            time=self.time,
            play_mode=client.play_mode,
            ball_kickable=client.ball_dist is not None and client.ball_dist <= self.kickable_area,
            say_msg_size=sp["say_msg_size"],
            goalie_max_moves=sp["goalie_max_moves"],
            player_size=sp["player_size"],
            kick_off_offside=sp["forbid_kick_off_offside"],
        )
        client._context = (key, ctx)
        return ctx

    @property
    def kickable_area(self) -> float:
        """player_size + kickable_margin + ball_size (the default player type's)."""
        sp = self.options.server
        return sp["player_size"] + sp["kickable_margin"] + sp["ball_size"]

    # -- cycles ---------------------------------------------------------------------------

    def end_cycle(self) -> dict[int, object]:
        """Close the current cycle for every session: returns each client's body command
        (None where it sent none). Before kick-off the wire time stays 0."""
        return {cid: c.session.new_cycle() for cid, c in self.clients.items()}

    # -- the init port --------------------------------------------------------------------

    def receive_init_port(self, addr: Address, data: bytes) -> list:
        known = self.client_at(addr)
        if known is not None:
            if known.slot.version >= 8:
                return [Send(known.id, known.addr, known.conn.send(ERR_ONLY_INIT))]
            return self.receive_dedicated(known.id, addr, data)
        try:
            req = parse_init_port(data)
        except RemoteProtocolError as exc:
            return [Send(None, addr, _plain(r)) for r in exc.replies]
        if req is None:
            return []
        if isinstance(req, MonitorInit):
            # monitors are not served; rcssserver would stream (show ...) to it
            return []
        try:
            if isinstance(req, Init):
                want_side, want_unum, game = (
                    self.placement(req) if self.placement else (None, None, None)
                )
                slot = self.roster.init(req, want_side, want_unum)
                return self._connect(
                    addr, slot, InitReply(slot.side, slot.unum, self.play_mode), True, game
                )
            assert isinstance(req, Reconnect)
            slot = self.roster.reconnect(req, self.play_mode == "play_on")
            for c in list(self.clients.values()):
                if c.slot.team == slot.team and c.slot.unum == slot.unum:
                    c.session.state = SessionState.GONE  # the new address takes the slot over
                    slot = c.slot
            return self._connect(addr, slot, ReconnectReply(slot.side, self.play_mode), False)
        except RemoteProtocolError as exc:
            return [Send(None, addr, _plain(r)) for r in exc.replies]

    def _connect(self, addr: Address, slot: Slot, reply, is_init: bool, game=None) -> list:
        cid = self._next_id
        self._next_id += 1
        conn = ServerConnection(slot.version)
        client = Client(cid, addr, slot, conn, PlayerSession(slot))
        self.clients[cid] = client
        out: list = [Opened(cid, addr, slot), Send(cid, addr, conn.send(reply))]
        out += [Send(cid, addr, d) for d in self.init_messages(client, game)]
        if is_init and slot.version >= 18:
            out.append(Send(cid, addr, conn.send(Ok("synch_see"))))
        if game and slot.version >= 7:
            # the substitutions the observed player was told of (teammates with their type)
            for unum, type_id in game.get("change_player_types", ()):
                out.append(Send(cid, addr, conn.send(ChangePlayerType(unum, type_id))))
        return out

    def init_messages(self, client: Client, game: dict | None = None) -> list[bytes]:
        """server_param, player_param and the player types, for v7+: the fake server's own,
        or those of the observed game (``game``: a sequence header's ``extra["game"]``)."""
        if client.slot.version < 7:
            return []
        conn = client.conn
        server, player, types = self.options.server, self.options.player, self.player_types
        if game:
            if game.get("server_params"):
                known = {k: v for k, v in game["server_params"].items() if k in server.SPECS}
                server = server.from_mapping(known, base=server)
            if game.get("player_params"):
                known = {k: v for k, v in game["player_params"].items() if k in player.SPECS}
                player = player.from_mapping(known, base=player)
            if game.get("player_types"):
                types = [PlayerType.from_mapping(t) for t in game["player_types"]]
        msgs = [
            conn.send(ServerParamMessage(server)),
            conn.send(PlayerParamMessage(player)),
        ]
        msgs += [conn.send(PlayerTypeMessage(t)) for t in types]
        return msgs

    # -- a dedicated port -----------------------------------------------------------------

    def receive_dedicated(self, client_id: int, addr: Address, data: bytes) -> list:
        client = self.clients.get(client_id)
        if client is None or addr != client.addr or client.session.state is SessionState.GONE:
            return []  # a stranger, or a closed port: the real kernel drops it
        dg = client.conn.receive_datagram(data)
        self.last_datagram = dg
        handled: Handled = client.session.handle(dg, self.context(client))
        out: list = []
        for event in handled.now:
            out.append(Send(client.id, client.addr, client.conn.send(event)))
        client.after_sense_body.extend(handled.after_sense_body)
        if client.session.state is SessionState.GONE:
            out.append(Closed(client.id))
        self.last_handled = handled
        return out


def _plain(event) -> bytes:
    """An error from the init port: version-independent, never compressed."""
    return frame(format_server_message(event, 19))
