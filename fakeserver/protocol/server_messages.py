"""Server-to-client messages: text to events and events to text, for every protocol version.

The formats follow rcssserver 19's serializers (serializerplayerstdv1/5/7/8/13/14/18.cpp,
bodysender.cpp, visualsenderplayer.cpp) and were checked byte for byte against every datagram of
the transcripts in ``shared/protocol/transcripts``.

The text here has no NUL and no compression: that is :mod:`.framing`'s job.
"""

from __future__ import annotations

import functools
import re

from .errors import LocalProtocolError, MessageParseError
from .events import (
    ChangePlayerType,
    Error,
    Hear,
    InitReply,
    ObjectName,
    Ok,
    PlayerParamMessage,
    PlayerTypeMessage,
    RawMessage,
    ReconnectReply,
    Score,
    See,
    SenseBody,
    ServerParamMessage,
    Think,
    VisualObject,
    Warning,
)
from .params import PlayerParams, PlayerType, ServerParams
from .sense_body import SenseBodyTemplate, format_sense_body, opt_int, parse_sense_body

__all__ = [
    "SenseBodyTemplate",
    "parse_server_message",
    "format_server_message",
    "parse_see",
    "format_see",
    "parse_sense_body",
    "format_sense_body",
    "object_name",
    "parse_object_name",
    "play_mode_of",
    "PLAY_MODES",
]

#: rcssserver's PLAYMODE_STRINGS (types.h), in order.
PLAY_MODES = (
    "",
    "before_kick_off",
    "time_over",
    "play_on",
    "kick_off_l",
    "kick_off_r",
    "kick_in_l",
    "kick_in_r",
    "free_kick_l",
    "free_kick_r",
    "corner_kick_l",
    "corner_kick_r",
    "goal_kick_l",
    "goal_kick_r",
    "goal_l",
    "goal_r",
    "drop_ball",
    "offside_l",
    "offside_r",
    "penalty_kick_l",
    "penalty_kick_r",
    "first_half_over",
    "pause",
    "human_judge",
    "foul_charge_l",
    "foul_charge_r",
    "foul_push_l",
    "foul_push_r",
    "foul_multiple_attack_l",
    "foul_multiple_attack_r",
    "foul_ballout_l",
    "foul_ballout_r",
    "back_pass_l",
    "back_pass_r",
    "free_kick_fault_l",
    "free_kick_fault_r",
    "catch_fault_l",
    "catch_fault_r",
    "indirect_free_kick_l",
    "indirect_free_kick_r",
    "penalty_setup_l",
    "penalty_setup_r",
    "penalty_ready_l",
    "penalty_ready_r",
    "penalty_taken_l",
    "penalty_taken_r",
    "penalty_miss_l",
    "penalty_miss_r",
    "penalty_score_l",
    "penalty_score_r",
    "illegal_defense_l",
    "illegal_defense_r",
    "penalty_onfield_l",
    "penalty_onfield_r",
    "penalty_foul_l",
    "penalty_foul_r",
    "goalie_catch_ball_l",
    "goalie_catch_ball_r",
)

_GOAL_MESSAGE = re.compile(r"(goal_[lr])_\d+\Z")


def play_mode_of(referee_message: str | None) -> str | None:
    """The play mode a referee message announces: the mode itself (``play_on``,
    ``kick_in_l`` ...), or ``goal_l`` for ``goal_l_2`` (rcssserver appends the score); None for
    messages that are not play modes (``foul_l``, ``yellow_card_l_5`` ...)."""
    if referee_message is None:
        return None
    if referee_message in PLAY_MODES:
        return referee_message
    m = _GOAL_MESSAGE.match(referee_message)
    return m.group(1) if m else None


# --------------------------------------------------------------------------------------------
# see
# --------------------------------------------------------------------------------------------

_SHORT_KIND = {"f": "flag", "g": "goal", "b": "ball", "p": "player", "l": "line"}
_LONG_KIND = {"flag": "flag", "goal": "goal", "ball": "ball", "player": "player", "line": "line"}
_CLOSE_KIND = {
    "F": "flag",
    "G": "goal",
    "B": "ball",
    "P": "player",
    "Flag": "flag",
    "Goal": "goal",
    "Ball": "ball",
    "Player": "player",
}

_OBJECT = re.compile(r" \(\(([^()]*)\) ([^()]*)\)")


def object_name(obj: VisualObject | ObjectName, long_names: bool) -> str:
    """The name of an object as rcssserver writes it (without the surrounding parentheses):
    long names (``flag``, ``player TeamA 2``) for v5 and below, short ones (``f``,
    ``p "TeamA" 2 goalie``) for v6 and above."""
    name = obj.name if isinstance(obj, VisualObject) else obj
    return name.long if long_names else name.short


# A pure memo of name text -> ObjectName: names repeat in every see (55 landmarks, the ball, a
# few dozen players), and building one is the dear part of parsing. It changes no result.
@functools.lru_cache(maxsize=4096)
def parse_object_name(name: str) -> ObjectName:
    """The :class:`ObjectName` of a name as written in a see (either form)."""
    close_kind = _CLOSE_KIND.get(name)
    if close_kind is not None:
        return ObjectName(close_kind, close=True)
    head, _, rest = name.partition(" ")
    kind = _SHORT_KIND.get(head) or _LONG_KIND.get(head)
    if kind is None:
        raise MessageParseError(f"unknown object name ({name})")
    if kind != "player":
        return ObjectName(kind, tuple(rest.split(" ")) if rest else ())
    if not rest:
        return ObjectName(kind)
    if rest[0] == '"':
        end = rest.find('"', 1)
        if end < 0:
            raise MessageParseError(f"unterminated team name in ({name})")
        team = rest[1:end]
        tail = rest[end + 1 :].split()
    else:
        parts = rest.split()
        team, tail = parts[0], parts[1:]
    unum = None
    goalie = False
    if tail:
        try:
            unum = int(tail[0])
        except ValueError:
            raise MessageParseError(f"bad uniform number in ({name})") from None
        if len(tail) == 2 and tail[1] == "goalie":
            goalie = True
        elif len(tail) > 1:
            raise MessageParseError(f"unexpected tokens in ({name})")
    return ObjectName(kind, (), team, unum, goalie)


def _to_int(tok: str) -> int:
    try:
        return int(tok)
    except ValueError:
        raise MessageParseError(f"expected an integer, got {tok!r}") from None


def _object_row(name_text: str, values: str) -> tuple:
    name = parse_object_name(name_text)
    toks = values.split(" ")
    n = len(toks)
    try:
        if name.kind != "player":
            if n == 2:
                return (name, float(toks[0]), int(toks[1]), None, None, None, None, None, None)
            if n == 4:
                return (
                    name,
                    float(toks[0]),
                    int(toks[1]),
                    float(toks[2]),
                    float(toks[3]),
                    None,
                    None,
                    None,
                    None,
                )
            if n == 1:
                return (name, None, int(toks[0]), None, None, None, None, None, None)
            raise MessageParseError(f"unexpected number of values for ({name_text}): {n}")
        action = None
        if toks[-1] in ("t", "k"):
            action = toks.pop()
            n -= 1
        if n == 1:
            return (name, None, int(toks[0]), None, None, None, None, None, action)
        if n == 2:
            return (name, float(toks[0]), int(toks[1]), None, None, None, None, None, action)
        if n == 3:
            return (
                name,
                float(toks[0]),
                int(toks[1]),
                None,
                None,
                None,
                None,
                int(toks[2]),
                action,
            )
        if 4 <= n <= 7:
            return (
                name,
                float(toks[0]),
                int(toks[1]),
                float(toks[2]),
                float(toks[3]),
                int(toks[4]) if n >= 5 else None,
                int(toks[5]) if n >= 6 else None,
                int(toks[6]) if n == 7 else None,
                action,
            )
        raise MessageParseError(f"unexpected number of values for ({name_text}): {n}")
    except ValueError as exc:
        raise MessageParseError(f"bad value in ({name_text}) {values}: {exc}") from None


_SEE_BODY = re.compile(r"(?: \(\([^()]*\) [^()]*\))*\Z")


def parse_see(text: str) -> See:
    """``(see T ...)`` in long or short names, any quality."""
    if not text.startswith("(see ") or not text.endswith(")"):
        raise MessageParseError(f"not a see message: {text[:40]!r}")
    space = text.find(" ", 5)
    if space < 0:
        return See(_to_int(text[5:-1]), ())
    time = _to_int(text[5:space])
    body = text[space:-1]
    if _SEE_BODY.match(body) is None:
        raise MessageParseError(f"bad see: {text[:80]!r}")
    row = _object_row
    return See(time, tuple([row(n, v) for n, v in _OBJECT.findall(body)]))


def format_see(see: See, version: int) -> str:
    """The see text for a client of ``version``: long names up to v5, short from v6.

    The objects are written as they are: choosing which to send (version, view cone, quality)
    is the caller's job."""
    long_names = version < 6
    out = [f"(see {see.time}"]
    append = out.append
    for name, dist, direction, dist_chg, dir_chg, body, head, point_dir, action in see.rows:
        text = name.long if long_names else name.short
        if dist is None:
            s = f" (({text}) {direction}"
        elif dist_chg is None:
            s = " ((%s) %g %d" % (text, dist, direction)
        elif body is None:
            s = " ((%s) %g %d %g %g" % (text, dist, direction, dist_chg, dir_chg)
        elif head is None:
            s = " ((%s) %g %d %g %g %d" % (text, dist, direction, dist_chg, dir_chg, body)
        else:
            s = " ((%s) %g %d %g %g %d %d" % (text, dist, direction, dist_chg, dir_chg, body, head)
        if point_dir is not None:
            s += " %d" % point_dir
        if action is None:
            append(s + ")")
        else:
            append(s + " " + action + ")")
    append(")")
    return "".join(out)


# --------------------------------------------------------------------------------------------
# hear
# --------------------------------------------------------------------------------------------

_HEAR = re.compile(r"\(hear (-?\d+) (\S+)(?: (.*))?\)\Z", re.S)
_HEAR_FULL = re.compile(r"(our|opp) (\d+) (.*)\Z", re.S)


def _unquote(msg: str) -> str:
    if len(msg) >= 2 and msg[0] == '"' and msg[-1] == '"':
        return msg[1:-1]
    return msg


def parse_hear(text: str) -> Hear:
    m = _HEAR.match(text)
    if m is None:
        raise MessageParseError(f"bad hear: {text[:60]!r}")
    time = int(m.group(1))
    who, rest = m.group(2), m.group(3)
    if who in ("our", "opp"):  # v8+ short forms: (hear T our UNUM) / (hear T opp)
        if who == "our":
            if rest is None:
                raise MessageParseError(f"bad hear: {text[:60]!r}")
            return Hear(time, "player", None, None, "our", _to_int(rest))
        if rest is not None:
            raise MessageParseError(f"bad hear: {text[:60]!r}")
        return Hear(time, "player", None, None, "opp", None)
    try:
        direction = float(who)
    except ValueError:
        direction = None
    if direction is None:  # referee, self, coach, online_coach_left/right
        if rest is None:
            raise MessageParseError(f"bad hear: {text[:60]!r}")
        return Hear(time, who, _unquote(rest))
    if rest is None:
        raise MessageParseError(f"bad hear: {text[:60]!r}")
    full = _HEAR_FULL.match(rest)
    if full is not None and full.group(3).startswith('"'):
        return Hear(
            time, "player", _unquote(full.group(3)), direction, full.group(1), int(full.group(2))
        )
    if rest.startswith('opp "'):
        return Hear(time, "player", _unquote(rest[4:]), direction, "opp", None)
    return Hear(time, "player", _unquote(rest), direction)


def format_hear(h: Hear, version: int) -> str:
    """hear in the form of ``version`` (serializerplayerstdv1/7/8): quotes from v7 (not for the
    referee, nor for clang messages, which are s-expressions); ``our UNUM`` / ``opp`` from v8."""
    sender = h.sender
    if sender == "referee":
        return f"(hear {h.time} referee {h.message})"
    quote = version >= 7 and not (h.message or "").startswith("(")
    msg = f'"{h.message}"' if quote else h.message
    if sender == "player":
        if h.message is None:  # capacity exceeded, v8+
            if h.team == "our":
                return f"(hear {h.time} our {h.unum})"
            return f"(hear {h.time} opp)"
        if h.direction is None:
            raise LocalProtocolError("a player's hear needs a direction")
        if version >= 8 and h.team == "our":
            return "(hear %d %g our %d %s)" % (h.time, h.direction, h.unum, msg)
        if version >= 8 and h.team == "opp":
            return "(hear %d %g opp %s)" % (h.time, h.direction, msg)
        return "(hear %d %g %s)" % (h.time, h.direction, msg)
    return f"(hear {h.time} {sender} {msg})"


# --------------------------------------------------------------------------------------------
# everything else, and dispatch
# --------------------------------------------------------------------------------------------

_INIT = re.compile(r"\(init ([lr]) (\d+) (\w+)\)\Z")
_RECONNECT = re.compile(r"\(reconnect ([lr]) (\w+)\)\Z")
_REPLY = re.compile(r"\((ok|error|warning) (\w+)(?: ([^\n]*))?\)\Z")
_SCORE = re.compile(r"\(score (-?\d+) (\d+) (\d+)\)\Z")
_CPT = re.compile(r"\(change_player_type (\d+)(?: (\d+))?\)\Z")


def parse_server_message(text: str, version: int) -> object:
    """One server message (text without NUL) as an event.

    ``version`` is the receiving client's protocol version: it tells the v7 positional
    parameter messages from the named ones, and nothing else (names and layouts are
    recognised by their shape)."""
    if text.startswith("(see "):
        return parse_see(text)
    if text.startswith("(sense_body "):
        return parse_sense_body(text)
    if text.startswith("(hear "):
        return parse_hear(text)
    if text == "(think)":
        return Think()
    if text.startswith("(player_type "):
        return PlayerTypeMessage(PlayerType.parse(text, version))
    if text.startswith("(server_param "):
        return ServerParamMessage(ServerParams.parse(text, version))
    if text.startswith("(player_param "):
        return PlayerParamMessage(PlayerParams.parse(text, version))
    m = _INIT.match(text)
    if m:
        return InitReply(m.group(1), int(m.group(2)), m.group(3))
    m = _RECONNECT.match(text)
    if m:
        return ReconnectReply(m.group(1), m.group(2))
    m = _SCORE.match(text)
    if m:
        return Score(int(m.group(1)), int(m.group(2)), int(m.group(3)))
    m = _CPT.match(text)
    if m:
        return ChangePlayerType(int(m.group(1)), opt_int(m.group(2)))
    m = _REPLY.match(text)
    if m:
        kind, subject, detail = m.groups()
        if kind == "ok":
            return Ok(subject, detail)
        if detail is None:
            return Error(subject) if kind == "error" else Warning(subject)
    if text.startswith("(") and text.rstrip("\n").endswith(")"):
        return RawMessage(text)
    raise MessageParseError(f"not a server message: {text[:60]!r}")


def format_server_message(event: object, version: int) -> str:
    """The text (without NUL) rcssserver sends for ``event`` to a client of ``version``."""
    t = type(event)
    if t is See:
        return format_see(event, version)
    if t is SenseBody:
        return format_sense_body(event, version)
    if t is Hear:
        return format_hear(event, version)
    if t is Think:
        return "(think)"
    if t is InitReply:
        return f"(init {event.side} {event.unum} {event.play_mode})"
    if t is ReconnectReply:
        return f"(reconnect {event.side} {event.play_mode})"
    if t is ServerParamMessage or t is PlayerParamMessage:
        return event.params.format(version)
    if t is PlayerTypeMessage:
        return event.player_type.format(version)
    if t is Ok:
        if event.detail is None:
            return f"(ok {event.subject})"
        return f"(ok {event.subject} {event.detail})"
    if t is Error:
        return f"(error {event.reason})"
    if t is Warning:
        return f"(warning {event.reason})"
    if t is Score:
        return f"(score {event.time} {event.ours} {event.theirs})"
    if t is ChangePlayerType:
        if event.type_id is None:
            return f"(change_player_type {event.unum})"
        return f"(change_player_type {event.unum} {event.type_id})"
    if t is RawMessage:
        return event.text
    raise LocalProtocolError(f"not a server message event: {event!r}")
