"""Per-client codec objects in the manner of h11's ``Connection``: no sockets, no clock.

* :class:`ServerConnection` is the server's side of one player: ``receive_datagram(bytes)``
  gives a :class:`PlayerDatagram` (commands and the protocol-level replies), ``send(event)``
  gives the datagram to put on the wire for this player's version and compression.
* :class:`ClientConnection` is a player's side: ``send(command)`` gives the bytes to send,
  ``receive_datagram(bytes)`` gives the server's event. It learns its protocol version from the
  init it sends.

Both hold only framing state (version, compression); what commands *do* is the daemon's.
"""

from __future__ import annotations

from .client_messages import format_command, parse_player_datagram
from .errors import LocalProtocolError, MessageParseError
from .events import Init, Ok, PlayerDatagram
from .framing import compress, decompress, frame, unframe
from .server_messages import format_server_message, parse_server_message

__all__ = ["ServerConnection", "ClientConnection"]


class ServerConnection:
    """The server's codec for one player of protocol ``version`` (1..19)."""

    __slots__ = ("version", "compression")

    def __init__(self, version: int) -> None:
        if not 1 <= version <= 19:
            raise LocalProtocolError(f"unsupported protocol version {version}")
        self.version = version
        self.compression = 0

    def receive_datagram(self, data: bytes) -> PlayerDatagram:
        """Parse one datagram from the player's dedicated port (decompressed first once
        compression is on, as ``RemoteClient::processMsg`` does)."""
        if self.compression > 0 and data:
            try:
                data = decompress(data)
            except MessageParseError:
                return PlayerDatagram(syntax_error=True)
        return parse_player_datagram(data)

    def text(self, event: object) -> str:
        return format_server_message(event, self.version)

    def send(self, event: object) -> bytes:
        """The datagram for ``event``. An ``(ok compression N)`` itself goes out plain, and
        switches compression on for everything after it."""
        data = frame(format_server_message(event, self.version), self.compression)
        if type(event) is Ok and event.subject == "compression" and event.detail is not None:
            level = int(event.detail)
            if 0 <= level <= 9:
                self.compression = level
        return data

    def send_text(self, text: str) -> bytes:
        """A pre-rendered message (see :meth:`text`) as a datagram."""
        return frame(text, self.compression)


class ClientConnection:
    """A player's codec: what the stub agents and trace readers speak.

    ``terminator`` is what ends each datagram: ``b"\\0"`` (rcssclient, helios-base), ``b""``
    (ORCA), or ``"pad"`` to pad with NULs to 4096 bytes as Krislet does."""

    __slots__ = ("version", "compression", "terminator")

    def __init__(self, version: int = 3, terminator: bytes | str = b"\0") -> None:
        self.version = version
        self.compression = 0
        self.terminator = terminator

    def _frame(self, text: str) -> bytes:
        data = text.encode("latin-1")
        if self.terminator == "pad":
            data = data.ljust(4096, b"\0")
        else:
            data += self.terminator
        if self.compression > 0:
            data = compress(data, self.compression)
        return data

    def send(self, *commands: object) -> bytes:
        """One datagram carrying ``commands`` (several commands go back to back, as
        ``(turn 10)(turn_neck 10)``). An :class:`Init` sets this side's version."""
        for cmd in commands:
            if type(cmd) is Init:
                self.version = int(cmd.version)
        return self._frame("".join(format_command(c) for c in commands))

    def receive_datagram(self, data: bytes) -> object:
        event = parse_server_message(unframe(data, self.compression > 0), self.version)
        if type(event) is Ok and event.subject == "compression" and event.detail is not None:
            level = int(event.detail)
            if 0 <= level <= 9:
                self.compression = level
        return event
