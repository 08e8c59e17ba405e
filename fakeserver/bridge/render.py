"""Domain scenes to codec events and back: where ``sequences`` meets the wire.

``sequences`` knows nothing of messages; this module turns its :class:`Scene` parts into the
codec's :class:`See`, :class:`SenseBody` and :class:`Hear` for a client's protocol version,
and parsed events back into domain values (for trace import and the case log).

Per version (rcssserver's rules): v1-3 do not see the line flags (object version 4); players'
body direction is sent from v4 and head direction from v5, the point direction from v8 and the
tackle/kick mark from v13; the goalie mark needs short names (v6+).
"""

from __future__ import annotations

import bisect
import functools

import attrs

from sequences.cases.scene import COUNTERS, BodySense, Heard, Scene, SeenObject

from ..protocol import Hear, ObjectName, See, SenseBody, format_see, parse_see

__all__ = [
    "see_event",
    "sense_body_event",
    "hear_event",
    "seen_objects",
    "body_sense",
    "heard",
    "wire_scene",
    "see_tail",
    "low_quality",
    "see_text_class",
]

_LINE_FLAG_MARKERS = frozenset(["t", "b", "r", "l"])


def _object_version(o: SeenObject) -> int:
    """rcssserver's objectVersion: the flags on the lines outside the field are version 4."""
    if (
        o.kind == "flag"
        and len(o.marker) >= 2
        and o.marker[0] in _LINE_FLAG_MARKERS
        and o.marker[1] in ("0", "r", "l", "t", "b")
        and o.marker[-1].isdigit()
    ):
        return 4
    return 1


@functools.lru_cache(maxsize=4096)
def _object_name(kind: str, marker: tuple, team, unum, goalie: bool, close: bool) -> ObjectName:
    """An object's name as the codec writes it, made once per identity: a pure function of
    its fields, and a game has about a hundred (the name's texts are made when it is built)."""
    return ObjectName(kind, marker, team, unum, goalie, close)


def _name(o: SeenObject, version: int) -> ObjectName:
    if o.kind == "player":
        return _object_name("player", (), o.team, o.unum, o.goalie and version >= 6, o.close)
    return _object_name(o.kind, () if o.close else o.marker, None, None, False, o.close)


def _i(v: float | None) -> int | None:
    return None if v is None else int(round(v))


#: the versions at which a see's text changes (every version test in :func:`see_event`,
#: :func:`_name` and ``format_see``): versions between two steps are sent the same text
#: (``tests/test_compiled.py`` holds every version to the codec's own output)
SEE_VERSION_STEPS = (4, 5, 6, 8, 13)


def see_text_class(version: int) -> int:
    """Versions of one class are sent the same see text for the same objects."""
    return bisect.bisect_right(SEE_VERSION_STEPS, version)


def see_event(time: int, objects, version: int, recorded_flags: bool = False) -> See:
    """A see for a client of ``version`` from domain objects (their values as they are).
    A seen player's kick or tackle flag goes where rcssserver's v13 serializer puts it;
    ``recorded_flags``: wherever the recording has one (a trace written back as it came)."""
    rows = []
    for o in objects:
        if version < 4 and _object_version(o) >= 4:
            continue
        name = _name(o, version)
        body = head = point = action = None
        dist_chg, dir_chg = o.dist_chg, o.dir_chg
        if o.kind == "player" and o.unum is not None and not o.close:
            if dist_chg is not None:
                body = _i(o.body) if version >= 4 else None
                head = _i(o.head) if version >= 5 and body is not None else None
            if version >= 8 and (dist_chg is None or head is not None):
                point = _i(o.point_dir)
        if o.kind == "player" and recorded_flags:
            action = o.action
        elif o.kind == "player" and not o.close and o.dist is not None:
            # rcssserver flags every player it gives a distance, its number seen or not: from
            # v13 a tackle (t) or a kick (k), v8-v12 a tackle only
            # (SerializerPlayerStdv13/Stdv8::serializeVisualPlayer); v7 and older, nothing
            if version >= 13:
                action = o.action
            elif version >= 8 and o.action == "t":
                action = "t"
        if o.close or o.dist is None:
            dist_chg = dir_chg = None
        rows.append((name, o.dist, int(round(o.dir)), dist_chg, dir_chg, body, head, point, action))
    return See(time, tuple(rows))


def seen_objects(see: See) -> tuple[SeenObject, ...]:
    out = []
    for name, dist, direction, dist_chg, dir_chg, body, head, point, action in see.rows:
        out.append(
            SeenObject(
                name.kind,
                name.marker,
                name.team,
                name.unum,
                name.goalie,
                name.close,
                dist,
                float(direction),
                dist_chg,
                dir_chg,
                None if body is None else float(body),
                None if head is None else float(head),
                None if point is None else float(point),
                action,
            )
        )
    return tuple(out)


_COUNTER_FIELDS = COUNTERS


def sense_body_event(time: int, body: BodySense) -> SenseBody:
    """A sense_body event carrying ``body`` (fields the client's version lacks are simply not
    written by the codec)."""
    c = dict(body.counters)
    arm = body.arm or (0, 0, 0.0, 0.0, 0)
    tackle = body.tackle or (0, 0)
    foul = body.foul or (0, "none")
    fp = body.focus_point or (0.0, 0.0)
    return SenseBody(
        time=time,
        view_quality=body.view_quality,
        view_width=body.view_width,
        stamina=body.stamina,
        effort=body.effort,
        capacity=body.capacity,
        speed=body.speed,
        speed_dir=_i(body.speed_dir),
        head_angle=_i(body.head_angle),
        kick=c.get("kick", 0),
        dash=c.get("dash", 0),
        turn=c.get("turn", 0),
        say=c.get("say", 0),
        turn_neck=c.get("turn_neck", 0),
        catch=c.get("catch", 0),
        move=c.get("move", 0),
        change_view=c.get("change_view", 0),
        change_focus=c.get("change_focus", 0),
        arm_movable=int(arm[0]),
        arm_expires=int(arm[1]),
        arm_target_dist=float(arm[2]),
        arm_target_dir=int(arm[3]),
        arm_count=int(arm[4]),
        focus_target=body.focus_target,
        focus_count=body.focus_count or 0,
        tackle_expires=int(tackle[0]),
        tackle_count=int(tackle[1]),
        collision=body.collision or (),
        foul_charged=int(foul[0]),
        foul_card=str(foul[1]),
        focus_point_dist=float(fp[0]),
        focus_point_dir=float(fp[1]),
    )


def body_sense(sb: SenseBody) -> BodySense:
    counters = tuple(
        sorted(
            (name, getattr(sb, name)) for name in _COUNTER_FIELDS if getattr(sb, name) is not None
        )
    )
    arm = None
    if sb.arm_count is not None:
        arm = (
            sb.arm_movable,
            sb.arm_expires,
            sb.arm_target_dist,
            float(sb.arm_target_dir),
            sb.arm_count,
        )
    return BodySense(
        view_quality=sb.view_quality,
        view_width=sb.view_width,
        stamina=sb.stamina,
        effort=sb.effort,
        capacity=sb.capacity,
        speed=sb.speed,
        speed_dir=None if sb.speed_dir is None else float(sb.speed_dir),
        head_angle=None if sb.head_angle is None else float(sb.head_angle),
        counters=counters,
        arm=arm,
        focus_target=sb.focus_target,
        focus_count=sb.focus_count,
        tackle=None if sb.tackle_count is None else (sb.tackle_expires, sb.tackle_count),
        collision=sb.collision,
        foul=None if sb.foul_charged is None else (sb.foul_charged, sb.foul_card),
        focus_point=None
        if sb.focus_point_dist is None
        else (sb.focus_point_dist, sb.focus_point_dir),
    )


def hear_event(time: int, h: Heard) -> Hear:
    return Hear(time, h.sender, h.message, h.direction, h.team, h.unum)


def heard(h: Hear) -> Heard:
    return Heard(h.sender, h.message, h.direction, h.team, h.unum)


def wire_scene(scene: Scene, version: int) -> Scene:
    """The scene as an agent of ``version`` reads it off the wire: through the codec's
    formatting and parsing (its rounding of distances and directions)."""
    if scene.objects is None:
        return scene
    see = parse_see(format_see(see_event(0, scene.objects, version), version))
    return attrs.evolve(scene, objects=seen_objects(see))


def see_tail(objects: tuple[SeenObject, ...], version: int, recorded_flags: bool = False) -> str:
    """``format_see`` without the ``(see T`` head: what follows the time."""
    text = format_see(see_event(0, objects, version, recorded_flags), version)
    return text[len("(see 0") :]


def low_quality(objects: tuple[SeenObject, ...]) -> tuple[SeenObject, ...]:
    """What a player in low view quality gets: directions only."""
    return tuple(
        attrs.evolve(
            o, dist=None, dist_chg=None, dir_chg=None, body=None, head=None, point_dir=None
        )
        for o in objects
    )
