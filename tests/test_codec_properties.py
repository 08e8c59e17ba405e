"""Properties of the codec, with hypothesis.

* Random and mutated datagrams never raise anything but the codec's own ProtocolError
  (the dedicated-port parser never raises at all: garbage is a syntax error reply).
* parse(format(event)) == event for generated events of every kind and version.
"""

from __future__ import annotations

import contextlib

from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from fakeserver.protocol import (
    AttentionTo,
    Catch,
    ChangeFocus,
    ChangeView,
    Clang,
    Compression,
    Dash,
    Done,
    Ear,
    Hear,
    Init,
    Kick,
    LongKick,
    Move,
    ObjectName,
    PlayerParams,
    PlayerType,
    PointTo,
    ProtocolError,
    Say,
    ScoreRequest,
    See,
    SenseBody,
    SenseBodyRequest,
    ServerConnection,
    ServerParams,
    SynchSee,
    Tackle,
    Turn,
    TurnNeck,
    VisualObject,
    format_command,
    format_init,
    format_server_message,
    parse_commands,
    parse_init_port,
    parse_player_datagram,
    parse_server_message,
)
from fakeserver.protocol.params import PLAYER_TYPE_KEYS, SERVER_PARAM_SPECS

settings.register_profile("ci", max_examples=200, deadline=None)
settings.load_profile("ci")

# ---------------------------------------------------------------------------------- garbage

SAMPLE_CLIENT = [
    b"(init TeamA (version 19))\0",
    b"(dash 50 30)(turn_neck 10)\0",
    b'(say "hi there")',
    b"(change_view wide low)\0",
    b"(ear (on our complete))\0",
    b"(reconnect TeamA 2)\0",
]
SAMPLE_SERVER = [
    '(see 0 ((f c t) 4.3 45 0 0) ((b) 0.7 0 0 0) ((p "TeamA" 2) 9 -28 0 0 -28 -28 k) ((l r) 53 90))',
    "(sense_body 0 (view_mode high normal) (stamina 8000 1 130600) (speed 0 0) (head_angle 0) "
    "(kick 0) (dash 0) (turn 0) (say 0) (turn_neck 0) (catch 0) (move 0) (change_view 0) "
    "(change_focus 0) (arm (movable 0) (expires 0) (target 0 0) (count 0)) (focus (target none) "
    "(count 0)) (tackle (expires 0) (count 0)) (collision none) (foul (charged 0) (card none)) "
    "(focus_point 0 0))",
    '(hear 6 151 our 1 "hi")',
    "(server_param (audio_cut_dist 50)(auto_mode 0))",
    "(player_type (id 0)(player_speed_max 1.05))",
]


@st.composite
def mutated(draw, samples):
    data = bytearray(draw(st.sampled_from(samples)))
    for _ in range(draw(st.integers(1, 6))):
        op = draw(st.sampled_from(["flip", "insert", "delete", "truncate"]))
        if not data:
            break
        i = draw(st.integers(0, len(data) - 1))
        if op == "flip":
            data[i] = draw(st.integers(0, 255))
        elif op == "insert":
            data.insert(i, draw(st.sampled_from(b'() \0"-.e0a')))
        elif op == "delete":
            del data[i]
        else:
            del data[i:]
    return bytes(data)


@given(st.one_of(st.binary(max_size=300), mutated(SAMPLE_CLIENT)))
@example(b"(" + b"a" * 9000 + b")\0")
@example(b"(turn 1)" * 1024 + b"\0")
def test_dedicated_port_parser_never_raises(data):
    dg = parse_player_datagram(data)
    assert isinstance(dg.commands, tuple)
    for version in (3, 7, 8, 19):
        dg.replies_before(version)
    dg.replies_after()
    # compressed sessions get garbage too
    conn = ServerConnection(13)
    conn.compression = 1
    conn.receive_datagram(data)


@given(st.one_of(st.binary(max_size=300), mutated(SAMPLE_CLIENT)))
def test_init_port_parser_raises_only_protocol_errors(data):
    try:
        parse_init_port(data)
    except ProtocolError as exc:
        assert exc.replies  # every rejection carries rcssserver's reply


@given(
    st.one_of(
        st.text(max_size=200),
        mutated([s.encode() for s in SAMPLE_SERVER]).map(lambda b: b.decode("latin-1")),
    ),
    st.sampled_from([3, 5, 7, 8, 13, 19]),
)
def test_server_message_parser_raises_only_protocol_errors(text, version):
    with contextlib.suppress(ProtocolError):
        parse_server_message(text, version)


# --------------------------------------------------------------------------- round trips


def g6(x: float) -> float:
    """A float that survives %g (6 significant digits)."""
    return float("%g" % x)


finite = st.floats(-1e4, 1e4, allow_nan=False, allow_infinity=False)
pos = st.floats(0, 200, allow_nan=False).map(g6)
deg = st.integers(-180, 180)
small = finite.map(g6)
team_names = st.text(
    "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789_-", min_size=1, max_size=15
).filter(lambda s: not s[0].isdigit() and s[0] != "-")
MARKERS = [
    ("c",),
    ("c", "t"),
    ("r", "t"),
    ("g", "r", "b"),
    ("p", "l", "c"),
    ("t", "r", "10"),
    ("b", "0"),
]


@st.composite
def visual_objects(draw, version):
    kind = draw(st.sampled_from(["flag", "goal", "ball", "player", "line"]))
    close = kind != "line" and draw(st.booleans()) and draw(st.booleans())
    marker = ()
    team = unum = None
    goalie = False
    if not close:
        if kind == "flag":
            marker = draw(st.sampled_from(MARKERS))
        elif kind in ("goal", "line"):
            marker = (draw(st.sampled_from("lrtb")),)
        elif kind == "player":
            team = draw(st.none() | team_names)
            if team is not None:
                unum = draw(st.none() | st.integers(1, 11))
            goalie = unum is not None and version >= 6 and draw(st.booleans())
    low = draw(st.booleans()) and not close
    dist = None if low else draw(pos)
    direction = draw(deg)
    dist_chg = dir_chg = body = head = point = action = None
    if not low and not close:
        if draw(st.booleans()):
            dist_chg, dir_chg = draw(small), draw(small)
            if kind == "player" and unum is not None and version >= 4:
                body = draw(deg)
                if version >= 5:
                    head = draw(deg)
        if (
            kind == "player"
            and unum is not None
            and version >= 8
            and (dist_chg is None or head is not None)
        ):
            point = draw(st.none() | deg)
    if kind == "player" and unum is not None and version >= 13:
        action = draw(st.sampled_from([None, "t", "k"]))
    name = ObjectName(kind, marker, team, unum, goalie, close)
    return VisualObject(name, dist, direction, dist_chg, dir_chg, body, head, point, action)


@st.composite
def sees(draw):
    version = draw(st.integers(1, 19))
    objs = draw(st.lists(visual_objects(version), max_size=40))
    return version, See.from_objects(draw(st.integers(0, 6000)), objs)


@given(sees())
def test_see_round_trips(vs):
    version, see = vs
    again = parse_server_message(format_server_message(see, version), version)
    assert again == see
    assert again.objects == see.objects


@st.composite
def sense_bodies(draw):
    v = draw(st.integers(1, 19))
    i = st.integers(0, 10_000)

    def opt(cond, strat):
        return draw(strat) if cond else None

    v8 = v >= 8
    return v, SenseBody(
        time=draw(i),
        view_quality=draw(st.sampled_from(["high", "low"])),
        view_width=draw(st.sampled_from(["narrow", "normal", "wide"])),
        stamina=draw(pos),
        effort=draw(pos),
        capacity=opt(v >= 13, pos),
        speed=draw(pos),
        speed_dir=opt(v >= 6, deg),
        head_angle=opt(v >= 5, deg),
        kick=draw(i),
        dash=draw(i),
        turn=draw(i),
        say=draw(i),
        turn_neck=opt(v >= 5, i),
        catch=opt(v >= 7, i),
        move=opt(v >= 7, i),
        change_view=opt(v >= 7, i),
        change_focus=opt(v >= 18, i),
        arm_movable=opt(v8, i),
        arm_expires=opt(v8, i),
        arm_target_dist=opt(v8, pos),
        arm_target_dir=opt(v8, deg),
        arm_count=opt(v8, i),
        focus_target=opt(v8, st.none() | st.tuples(st.sampled_from("lr"), st.integers(1, 11))),
        focus_count=opt(v8, i),
        tackle_expires=opt(v8, i),
        tackle_count=opt(v8, i),
        collision=opt(
            v >= 12,
            st.sampled_from([(), ("ball",), ("player", "post"), ("ball", "player", "post")]),
        ),
        foul_charged=opt(v >= 14, i),
        foul_card=opt(v >= 14, st.sampled_from(["none", "yellow", "red"])),
        focus_point_dist=opt(v >= 18, pos),
        focus_point_dir=opt(v >= 18, small),
    )


@given(sense_bodies())
def test_sense_body_round_trips(vs):
    version, sb = vs
    assert parse_server_message(format_server_message(sb, version), version) == sb


say_text = st.text(
    "abcdefghijklmnopqrstuvwxyzABCDEFGHIJ0123456789.+*/?<>_-", min_size=1, max_size=10
)


@st.composite
def hears(draw):
    v = draw(st.integers(1, 19))
    t = draw(st.integers(0, 6000))
    kind = draw(st.sampled_from(["referee", "self", "player", "coach", "short"]))
    if kind == "referee":
        return v, Hear(t, "referee", draw(st.sampled_from(["play_on", "kick_off_l", "goal_r_1"])))
    if kind == "self":
        return v, Hear(t, "self", draw(say_text))
    if kind == "coach" and v >= 7:
        return v, Hear(t, draw(st.sampled_from(["coach", "online_coach_left"])), draw(say_text))
    direction = float(draw(deg))
    if v >= 8:
        if kind == "short":
            team = draw(st.sampled_from(["our", "opp"]))
            return v, Hear(
                t, "player", None, None, team, draw(st.integers(1, 11)) if team == "our" else None
            )
        team = draw(st.sampled_from(["our", "opp"]))
        return v, Hear(
            t,
            "player",
            draw(say_text),
            direction,
            team,
            draw(st.integers(1, 11)) if team == "our" else None,
        )
    return v, Hear(t, "player", draw(say_text), direction)


@given(hears())
def test_hear_round_trips(vh):
    version, hear = vh
    assert parse_server_message(format_server_message(hear, version), version) == hear


num = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)
commands = st.one_of(
    st.builds(Dash, num),
    st.builds(Dash, num, num),
    st.builds(
        lambda left, right: Dash(left=left, right=right, legs_order="lr"),
        st.tuples(num, num),
        st.tuples(num, num),
    ),
    st.builds(lambda r: Dash(right=r, legs_order="r"), st.tuples(num, num)),
    st.builds(Turn, num),
    st.builds(TurnNeck, num),
    st.builds(ChangeFocus, num, num),
    st.builds(Kick, num, num),
    st.builds(LongKick, num, num),
    st.builds(Catch, num),
    st.builds(Move, num, num),
    st.builds(Tackle, num, st.none() | st.booleans()),
    st.builds(Say, say_text, st.booleans()),
    st.just(SenseBodyRequest()),
    st.just(ScoreRequest()),
    st.builds(
        ChangeView,
        st.sampled_from(["narrow", "normal", "wide"]),
        st.sampled_from([None, "high", "low"]),
    ),
    st.builds(Compression, st.integers(0, 9)),
    st.just(Done()),
    st.builds(PointTo, st.just(True), num, num),
    st.just(PointTo(False)),
    st.builds(
        AttentionTo,
        st.just(True),
        st.sampled_from(["our", "opp", "l", "r", "TeamB"]),
        st.integers(1, 11),
    ),
    st.just(AttentionTo(False)),
    st.builds(Clang, st.integers(0, 20), st.integers(0, 20)),
    st.builds(
        Ear,
        st.booleans(),
        st.sampled_from([None, "our", "opp", "TeamA"]),
        st.sampled_from([None, "p", "c"]),
    ),
    st.just(SynchSee()),
)


@given(st.lists(commands, min_size=1, max_size=5))
def test_commands_round_trip(cmds):
    # a say without quotes swallows everything after it (the lexer's longest match), as on
    # the real server; so an unquoted say may only come last
    cmds = [c for c in cmds if not (isinstance(c, Say) and not c.quoted)] + [
        c for c in cmds if isinstance(c, Say) and not c.quoted
    ][:1]
    text = "".join(format_command(c) for c in cmds)
    parsed, error = parse_commands(text)
    assert not error, text
    assert list(parsed) == cmds


@given(
    st.text(
        "".join(chr(c) for c in range(0x2B, 0x60)) + "abcdefghijklmnopqrstuvwxyz",
        min_size=1,
        max_size=15,
    ),
    st.integers(1, 19) | st.floats(1, 19.99).map(lambda x: round(x, 3)),
    st.booleans(),
)
def test_init_round_trips(team, version, goalie):
    init = Init(team, float(version), goalie)
    assert parse_init_port(format_init(init).encode() + b"\0") == init


int_params = [n for n, s in SERVER_PARAM_SPECS.items() if s.kind == "int" and s.named]
float_params = [n for n, s in SERVER_PARAM_SPECS.items() if s.kind == "float" and s.named]
bool_params = [n for n, s in SERVER_PARAM_SPECS.items() if s.kind == "bool"]


@given(
    st.dictionaries(st.sampled_from(int_params), st.integers(-(10**6), 10**6), max_size=5),
    st.dictionaries(st.sampled_from(float_params), small, max_size=5),
    st.dictionaries(st.sampled_from(bool_params), st.booleans(), max_size=5),
    st.sampled_from([8, 9, 13, 15, 18, 19]),
)
@settings(suppress_health_check=[HealthCheck.too_slow])
def test_server_params_round_trip(ints, floats, bools, version):
    params = ServerParams.from_mapping({**ints, **floats, **bools})
    again = ServerParams.parse(params.format(version), version)
    for name in params.sent_names(version):
        assert again[name] == params[name]


@given(
    st.lists(small, min_size=len(PLAYER_TYPE_KEYS) - 1, max_size=len(PLAYER_TYPE_KEYS) - 1),
    st.integers(0, 17),
)
def test_player_type_round_trips(values, type_id):
    pt = PlayerType((type_id, *values))
    assert PlayerType.parse(pt.format(19), 19) == pt
    assert PlayerType.parse(pt.format(7), 7).values[:12] == pt.values[:12]


@given(
    st.dictionaries(st.sampled_from(list(PlayerParams.SPECS)), st.integers(-100, 100), max_size=4)
)
def test_player_params_round_trip(values):
    pp = PlayerParams.from_mapping(values)
    assert PlayerParams.parse(pp.format(19), 19) == pp


@given(
    st.sampled_from([1, 4, 5, 6, 7, 8, 12, 13, 14, 18, 19]),
    st.lists(
        st.sampled_from(
            [
                "(dash 50)",
                "(turn 30)",
                "(kick 20 0)",
                "(turn_neck 10)",
                "(change_view wide)",
                "(change_view narrow low)",
                "(say hi)",
                "(attentionto our 3)",
                "(pointto 5 10)",
                "(tackle 30)",
                "(catch 0)",
                "(move 0 0)",
            ]
        ),
        max_size=12,
    ),
    st.floats(0, 8000).map(lambda x: round(x, 1)),
)
@settings(max_examples=100, deadline=None)
def test_a_sense_body_template_formats_as_the_whole_event(version, commands, stamina):
    """The daemon's per-cycle path (a SenseBodyTemplate of the problem, counters filled in
    from the session) writes what formatting the session's whole sense_body event writes."""
    import attrs as _attrs

    from fakeserver.bridge.render import sense_body_event
    from fakeserver.core.roster import Slot
    from fakeserver.core.session import CycleContext, PlayerSession
    from fakeserver.protocol import SenseBodyTemplate, format_sense_body
    from fakeserver.protocol.client_messages import parse_player_datagram
    from sequences.cases.scene import BodySense

    session = PlayerSession(Slot("A", "l", 3, version))
    base = sense_body_event(0, BodySense(stamina=stamina, capacity=120000.0, speed=0.3))
    for k, cmd in enumerate(commands):
        session.handle(parse_player_datagram(cmd.encode() + b"\0"), CycleContext(k, "play_on"))
        if k % 3 == 2:
            session.new_cycle()
    template = SenseBodyTemplate.of(base, version)
    expected = format_sense_body(reference_sense_body(session, base, 42), version)
    assert session.sense_body_text(template, 42) == expected
    # and the template keeps nothing of the counters it was made from
    other = _attrs.evolve(base, dash=7, kick=3)
    assert SenseBodyTemplate.of(other, version) == template


def reference_sense_body(session, base, time: int):
    import attrs as _attrs

    """The plain reference for the daemon's template path: ``base`` (the problem's body sense) as this player must see it: the counters, the
    view mode and the focus follow the player's own commands (rcssserver's rules)."""
    c = session.counters
    return _attrs.evolve(
        base,
        time=time,
        view_quality=session.view_quality,
        view_width=session.view_width,
        kick=c.kick,
        dash=c.dash,
        turn=c.turn,
        say=c.say,
        turn_neck=c.turn_neck,
        catch=c.catch,
        move=c.move,
        change_view=c.change_view,
        change_focus=c.change_focus,
        arm_count=c.arm,
        focus_target=session.focus_target,
        focus_count=c.focus,
        tackle_count=c.tackle,
    )
