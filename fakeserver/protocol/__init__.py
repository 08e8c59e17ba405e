"""Sans-IO codec of the rcssserver 19 player protocol, for both sides.

Bytes in, typed frozen events out; events in, bytes out. No sockets, no clock, no globals:
the daemon, the stub agents and the trace readers all speak through it.
"""

from .client_messages import (
    format_command,
    format_init,
    parse_commands,
    parse_init_port,
    parse_player_datagram,
)
from .connection import ClientConnection, ServerConnection
from .errors import LocalProtocolError, MessageParseError, ProtocolError, RemoteProtocolError
from .events import *  # noqa: F403 - the events are the public vocabulary
from .events import __all__ as _events_all
from .framing import MAX_MESSAGE, compress, decompress, frame, unframe
from .numbers import format_double, observed_distance, quantize
from .params import PlayerParams, PlayerType, ServerParams
from .server_messages import (
    PLAY_MODES,
    SenseBodyTemplate,
    format_see,
    format_sense_body,
    format_server_message,
    object_name,
    parse_see,
    parse_sense_body,
    parse_server_message,
    play_mode_of,
)

__all__ = [
    *_events_all,
    "ClientConnection",
    "ServerConnection",
    "ProtocolError",
    "RemoteProtocolError",
    "LocalProtocolError",
    "MessageParseError",
    "PlayerParams",
    "PlayerType",
    "ServerParams",
    "MAX_MESSAGE",
    "PLAY_MODES",
    "compress",
    "decompress",
    "frame",
    "unframe",
    "format_command",
    "format_init",
    "format_double",
    "format_see",
    "SenseBodyTemplate",
    "format_sense_body",
    "format_server_message",
    "object_name",
    "observed_distance",
    "parse_commands",
    "parse_init_port",
    "parse_player_datagram",
    "parse_see",
    "parse_sense_body",
    "parse_server_message",
    "quantize",
    "play_mode_of",
]
