"""sense_body messages: text to :class:`~.events.SenseBody` and back, for every protocol
version, and :class:`SenseBodyTemplate`, the per-cycle fast path that fills a made text
(rcssserver 19's bodysender.cpp; checked against the transcripts)."""

from __future__ import annotations

import bisect
import re

import attrs

from .errors import LocalProtocolError, MessageParseError
from .events import SenseBody

# --------------------------------------------------------------------------------------------
# sense_body
# --------------------------------------------------------------------------------------------

_N = r"(-?[0-9][0-9.e+-]*|-?nan|-?inf)"
_I = r"(-?\d+)"
_SENSE_BODY = re.compile(
    r"\(sense_body "
    + _I
    + r" \(view_mode (high|low) (narrow|normal|wide)\)"
    + r" \(stamina "
    + _N
    + " "
    + _N
    + "(?: "
    + _N
    + r")?\)"
    + r" \(speed "
    + _N
    + "(?: "
    + _I
    + r")?\)"
    + r"(?: \(head_angle "
    + _I
    + r"\))?"
    + r" \(kick "
    + _I
    + r"\) \(dash "
    + _I
    + r"\) \(turn "
    + _I
    + r"\) \(say "
    + _I
    + r"\)"
    + r"(?: \(turn_neck "
    + _I
    + r"\))?"
    + r"(?: \(catch "
    + _I
    + r"\) \(move "
    + _I
    + r"\) \(change_view "
    + _I
    + r"\))?"
    + r"(?: \(change_focus "
    + _I
    + r"\))?"
    + r"(?: \(arm \(movable "
    + _I
    + r"\) \(expires "
    + _I
    + r"\) \(target "
    + _N
    + " "
    + _I
    + r"\) \(count "
    + _I
    + r"\)\)"
    + r" \(focus \(target (none|[lr] \d+)\) \(count "
    + _I
    + r"\)\)"
    + r" \(tackle \(expires "
    + _I
    + r"\) \(count "
    + _I
    + r"\)\))?"
    + r"(?: \(collision (none|\((?:ball|player|post)\)(?: \((?:ball|player|post)\))*)\))?"
    + r"(?: \(foul \(charged "
    + _I
    + r"\) \(card (none|yellow|red)\)\))?"
    + r"(?: \(focus_point "
    + _N
    + " "
    + _N
    + r"\))?"
    + r"\)\Z"
)


def opt_int(s: str | None) -> int | None:
    return None if s is None else int(s)


def _opt_float(s: str | None) -> float | None:
    return None if s is None else float(s)


def parse_sense_body(text: str) -> SenseBody:
    m = _SENSE_BODY.match(text)
    if m is None:
        raise MessageParseError(f"bad sense_body: {text[:60]!r}")
    g = m.groups()
    try:
        focus = g[23]
        if focus is None or focus == "none":
            focus_target = None
        else:
            side, unum = focus.split(" ")
            focus_target = (side, int(unum))
        coll = g[27]
        if coll is None:
            collision = None
        elif coll == "none":
            collision = ()
        else:
            collision = tuple(c.strip("()") for c in coll.split(" "))
        return SenseBody(
            int(g[0]),
            g[1],
            g[2],
            float(g[3]),
            float(g[4]),
            _opt_float(g[5]),
            float(g[6]),
            opt_int(g[7]),
            opt_int(g[8]),
            int(g[9]),
            int(g[10]),
            int(g[11]),
            int(g[12]),
            opt_int(g[13]),
            opt_int(g[14]),
            opt_int(g[15]),
            opt_int(g[16]),
            opt_int(g[17]),
            opt_int(g[18]),
            opt_int(g[19]),
            _opt_float(g[20]),
            opt_int(g[21]),
            opt_int(g[22]),
            focus_target,
            opt_int(g[24]),
            opt_int(g[25]),
            opt_int(g[26]),
            collision,
            opt_int(g[28]),
            g[29],
            _opt_float(g[30]),
            _opt_float(g[31]),
        )
    except ValueError as exc:
        raise MessageParseError(f"bad number in sense_body: {exc}") from None


def _z(v, default=0):
    return default if v is None else v


def format_sense_body(sb: SenseBody, version: int) -> str:
    """The sense_body layout of ``version`` (bodysender.cpp): v5 adds head_angle and turn_neck,
    v6 the speed direction, v7 catch/move/change_view, v8 arm/focus/tackle, v12 collision,
    v13 the stamina capacity, v14 foul, v18 change_focus and focus_point."""
    return SenseBodyTemplate.of(sb, version).format(
        sb.time,
        sb.view_quality,
        sb.view_width,
        (
            sb.kick,
            sb.dash,
            sb.turn,
            sb.say,
            sb.turn_neck,
            sb.catch,
            sb.move,
            sb.change_view,
            sb.change_focus,
        ),
        sb.arm_count,
        sb.focus_target,
        sb.focus_count,
        sb.tackle_count,
    )


#: the versions at which a sense_body template's parts change (every version test in
#: :meth:`SenseBodyTemplate.of`; :meth:`~SenseBodyTemplate.format` reads its own version)
TEMPLATE_VERSION_STEPS = (5, 6, 8, 12, 13, 14, 18)


def template_class(version: int) -> int:
    """Versions of one class have templates with the same parts for the same body."""
    return bisect.bisect_right(TEMPLATE_VERSION_STEPS, version)


@attrs.frozen
class SenseBodyTemplate:
    """A sense_body of one version with the parts that only the body sense decides
    (stamina, speed, head angle, arm, tackle expiry, collision, foul, focus point) formatted
    once, and the parts a player's own commands change (time, view mode, the command
    counters, arm and tackle counts, focus) filled in by :meth:`format`: the daemon keeps a
    template per problem and version, and formats only the counters each cycle."""

    version: int
    body: str  # stamina, speed, head_angle
    arm: str  # the arm up to its count (v8+)
    tackle_expires: int
    tail: str  # collision, foul, focus_point and the closing parenthesis

    @classmethod
    def of(cls, sb: SenseBody, version: int) -> SenseBodyTemplate:
        if version < 1:
            raise LocalProtocolError(f"no sense_body for version {version}")
        out = []
        if version >= 13:
            out.append(" (stamina %g %g %g)" % (sb.stamina, sb.effort, _z(sb.capacity, 130600.0)))
        else:
            out.append(" (stamina %g %g)" % (sb.stamina, sb.effort))
        if version >= 6:
            out.append(" (speed %g %d)" % (sb.speed, _z(sb.speed_dir)))
        else:
            out.append(" (speed %g)" % sb.speed)
        if version >= 5:
            out.append(" (head_angle %d)" % _z(sb.head_angle))
        arm = ""
        if version >= 8:
            arm = " (arm (movable %d) (expires %d) (target %g %d) (count " % (
                _z(sb.arm_movable),
                _z(sb.arm_expires),
                _z(sb.arm_target_dist, 0.0),
                _z(sb.arm_target_dir),
            )
        tail = []
        if version >= 12:
            if sb.collision:
                tail.append(" (collision " + " ".join(f"({c})" for c in sb.collision) + ")")
            else:
                tail.append(" (collision none)")
        if version >= 14:
            tail.append(
                f" (foul (charged {_z(sb.foul_charged)}) (card {_z(sb.foul_card, 'none')}))"
            )
        if version >= 18:
            tail.append(
                " (focus_point %g %g)" % (_z(sb.focus_point_dist, 0.0), _z(sb.focus_point_dir, 0.0))
            )
        tail.append(")")
        return cls(version, "".join(out), arm, _z(sb.tackle_expires), "".join(tail))

    def format(
        self,
        time: int,
        view_quality: str,
        view_width: str,
        counters: tuple,
        arm_count,
        focus_target,
        focus_count,
        tackle_count,
    ) -> str:
        """The text, with ``counters`` the (kick, dash, turn, say, turn_neck, catch, move,
        change_view, change_focus) counts (None as 0)."""
        version = self.version
        kick, dash, turn, say, turn_neck, catch, move, change_view, change_focus = counters
        out = [
            f"(sense_body {time} (view_mode {view_quality} {view_width}){self.body}"
            f" (kick {kick}) (dash {dash}) (turn {turn}) (say {say})"
        ]
        if version >= 5:
            out.append(f" (turn_neck {_z(turn_neck)})")
        if version >= 7:
            out.append(f" (catch {_z(catch)}) (move {_z(move)}) (change_view {_z(change_view)})")
        if version >= 18:
            out.append(f" (change_focus {_z(change_focus)})")
        if version >= 8:
            focus = "none" if focus_target is None else f"{focus_target[0]} {focus_target[1]}"
            out.append(
                f"{self.arm}{_z(arm_count)})) (focus (target {focus}) (count {_z(focus_count)}))"
                f" (tackle (expires {self.tackle_expires}) (count {_z(tackle_count)}))"
            )
        out.append(self.tail)
        return "".join(out)
