"""Error types of the codec.

As in h11, a peer's mistake and our own are different things:

* :class:`RemoteProtocolError`: the peer sent bytes that rcssserver rejects. It carries the exact
  reply events the real server sends for them (for example ``(error illegal_command_form)``), so
  the daemon answers as rcssserver answers and goes on.
* :class:`LocalProtocolError`: our side asked the codec for something the protocol cannot say
  (a see for version 0, a sense_body without a required field, ...). That is a bug in the caller.
* :class:`MessageParseError`: a server message (or trace line) that the codec cannot read.

Every one of them derives from :class:`ProtocolError`, and nothing else ever leaves a codec call.
"""

from __future__ import annotations

__all__ = ["ProtocolError", "RemoteProtocolError", "LocalProtocolError", "MessageParseError"]


class ProtocolError(Exception):
    """Base class of every error the codec raises."""


class RemoteProtocolError(ProtocolError):
    """The peer sent something rcssserver rejects; ``replies`` is what the real server answers."""

    def __init__(self, message: str, replies: tuple = ()) -> None:
        super().__init__(message)
        self.replies = tuple(replies)


class LocalProtocolError(ProtocolError):
    """We asked the codec to produce something the protocol cannot express."""


class MessageParseError(ProtocolError):
    """A server-to-client message could not be parsed."""
