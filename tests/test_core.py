"""The sans-IO server core driven with plain calls: what each call returns, the state tables,
and the one action rule from a client's datagram to the case log and back through import."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fakeserver.bridge.actions import action_of, command_of
from fakeserver.bridge.importer import import_caselog
from fakeserver.core.feeding import FeedState
from fakeserver.core.servercore import Closed, Opened, Received, Send, ServerCore
from fakeserver.core.session import SessionState
from fakeserver.protocol import (
    Bye,
    ClientConnection,
    Dash,
    Init,
    Kick,
    LongKick,
    Move,
    Tackle,
    Turn,
    format_command,
    frame,
)
from fakeserver.protocol.events import Catch
from sequences.cases.caselog import CaseLogWriter, read_caselog
from sequences.cases.problem import ACTION_ARITY, Action

from helpers import numbered_sequence

ADDR = ("127.0.0.1", 40001)


def _connect(core: ServerCore, version: int = 19, addr=ADDR) -> int:
    conn = ClientConnection(version)
    got = core.receive_init_port(addr, conn.send(Init("T", float(version))))
    assert isinstance(got, Received)
    opened = [o for o in got.outputs if isinstance(o, Opened)]
    assert len(opened) == 1
    return opened[0].client


def _feed(core: ServerCore, n: int = 3):
    feed = core.queue.new(numbered_sequence(n), "test", None)
    core.queue.enqueue(feed)
    return feed


def _run_cycles(core: ServerCore, cid: int, datagrams: list[bytes], k0: int = 0):
    """Present one cycle per datagram, the datagram sent inside it; then close the last."""
    records = []
    for k, data in enumerate(datagrams, k0):
        records += core.begin_cycle(k).records
        core.receive_dedicated(cid, ADDR, data)
    records += core.begin_cycle(k0 + len(datagrams)).records
    return records


def test_a_receive_returns_what_it_parsed_and_ran():
    core = ServerCore()
    cid = _connect(core)
    got = core.receive_dedicated(cid, ADDR, b"(dash 50)(turn_neck 10)(sense_body)\0")
    assert got.client == cid
    assert [type(c) for c in got.datagram.commands] == [
        Dash,
        type(got.datagram.commands[1]),
        type(got.datagram.commands[2]),
    ]
    assert got.handled.body == Dash(50.0)
    # the requested sense_body is among the outputs, nothing is left to read back
    texts = [o.data for o in got.outputs if isinstance(o, Send)]
    assert len(texts) == 1 and texts[0].startswith(b"(sense_body 0 ")
    # a stranger on the client's port gets nothing and changes nothing
    assert core.receive_dedicated(cid, ("127.0.0.1", 9), b"(dash 1)\0") == Received()


def test_every_command_the_codec_parses_has_a_rule_in_the_session():
    import typing

    from fakeserver.core.session import _COMMANDS
    from fakeserver.protocol.events import BODY_COMMANDS, Command

    kinds = set(typing.get_args(Command))
    assert kinds == set(BODY_COMMANDS) | set(_COMMANDS)
    assert not set(BODY_COMMANDS) & set(_COMMANDS)


def test_commands_on_the_init_port_below_v8_are_the_clients_action(tmp_path):
    core = ServerCore()
    cid = _connect(core, version=7)
    _feed(core, 1)
    core.begin_cycle(0)
    got = core.receive_init_port(ADDR, b"(turn 30)\0")  # v7 may send commands to 6000
    assert got.client == cid and got.handled.body == Turn(30.0)
    records = core.begin_cycle(1).records
    record = core.case_record(records[0])
    assert record.action == Action("turn", (30.0,)) and record.executed
    assert record.commands[0].raw == "(turn 30)"


def test_v8_commands_on_the_init_port_are_refused_and_not_run():
    core = ServerCore()
    cid = _connect(core, version=19)
    got = core.receive_init_port(ADDR, b"(turn 30)\0")
    assert got.handled is None
    assert [o.data for o in got.outputs] == [b"(error only_init_allowed_on_init_port)\0"]
    assert core.clients[cid].answers.commands == []


def test_bye_closes_the_client_and_ends_its_sequence_incomplete():
    core = ServerCore()
    cid = _connect(core)
    feed = _feed(core, 5)
    core.begin_cycle(0)
    got = core.receive_dedicated(cid, ADDR, frame(format_command(Bye())))
    assert Closed(cid, "bye") in got.outputs
    assert feed.state is FeedState.INCOMPLETE
    (end,) = got.records
    assert not end.complete and end.reason == "bye" and end.presented == 0
    assert core.clients[cid].session.state is SessionState.GONE
    assert core.live == []
    # closing again does nothing
    assert core.close_client(cid, "again").outputs == ()


def test_the_state_tables_refuse_what_they_do_not_allow():
    core = ServerCore()
    cid = _connect(core)
    session = core.clients[cid].session
    with pytest.raises(ValueError, match="end_sequence"):
        session.transition("end_sequence")  # nothing is playing
    with pytest.raises(AttributeError):
        session.state = SessionState.GONE  # read-only: only the table changes it
    feed = _feed(core)
    with pytest.raises(ValueError, match="finish"):
        feed.transition("finish")  # a queued feed cannot be done
    session.transition("gone")
    with pytest.raises(ValueError):
        session.transition("start_sequence")  # gone is final


def test_a_sequence_runs_to_done_through_the_core():
    core = ServerCore()
    cid = _connect(core)
    feed = _feed(core, 3)
    records = _run_cycles(core, cid, [b"(dash 1)\0", b"(dash 2)\0", b"(kick 10 0)\0"])
    cases = [core.case_record(r) for r in records if hasattr(r, "step")]
    assert [c.action for c in cases] == [
        Action("dash", (1.0,)),
        Action("dash", (2.0,)),
        Action("kick", (10.0, 0.0)),
    ]
    assert feed.state is FeedState.DONE
    assert core.clients[cid].session.state is SessionState.IDLE
    assert records[-1].complete and records[-1].presented == 3


num = st.floats(-1e4, 1e4, allow_nan=False, allow_infinity=False).map(lambda x: round(x, 4))
body_commands = st.one_of(
    st.builds(Dash, num),
    st.builds(Dash, num, num),
    st.builds(lambda a, b: Dash(left=a, right=b, legs_order="lr"), st.tuples(num, num), st.tuples(num, num)),
    st.builds(lambda a: Dash(left=a, legs_order="l"), st.tuples(num, num)),
    st.builds(lambda a: Dash(right=a, legs_order="r"), st.tuples(num, num)),
    st.builds(Turn, num),
    st.builds(Kick, num, num),
    st.builds(LongKick, num, num),
    st.builds(Catch, num),
    st.builds(Move, num, num),
    st.builds(Tackle, num, st.none() | st.booleans()),
)


@settings(max_examples=60, deadline=None)
@given(st.lists(body_commands, min_size=1, max_size=6))
def test_every_body_command_logged_and_imported_is_the_same_action(tmp_path_factory, cmds):
    """The daemon's record of a cycle, written and read back by ``fakeserver import``, gives
    the action the importer gives the command in a trace; every record becomes a case."""
    path = tmp_path_factory.mktemp("log") / "cases.jsonl"
    core = ServerCore()
    cid = _connect(core)
    _feed(core, len(cmds))
    datagrams = [frame(format_command(c)) for c in cmds]
    records = _run_cycles(core, cid, datagrams)
    writer = CaseLogWriter(path)
    for r in records:
        if hasattr(r, "step"):
            writer.write_case(core.case_record(r))
        else:
            writer.write_end(r)
    writer.close()
    log = read_caselog(path)
    assert not log.errors
    # what the codec reads back of each datagram is what the client meant
    wanted = [action_of(core.clients[cid].conn.receive_datagram(d).commands[0]) for d in datagrams]
    assert [c.action for c in log.cases] == wanted
    episodes, report = import_caselog(path)
    assert report.cases == len(cmds) and not report.errors
    assert [c.action for e in episodes for c in e.cases] == wanted


actions = st.sampled_from(sorted(ACTION_ARITY)).flatmap(
    lambda name: st.sampled_from(ACTION_ARITY[name]).flatmap(
        lambda n: st.tuples(*[num] * n).map(lambda args: Action(name, args))
    )
)


@given(actions)
def test_an_action_is_its_command(action):
    if action.name == "tackle" and len(action.args) == 2:
        action = Action("tackle", (action.args[0], float(action.args[1] > 0)))
    assert action_of(command_of(action)) == action


def test_a_case_log_without_header_is_still_read(tmp_path):
    core = ServerCore()
    cid = _connect(core)
    _feed(core, 1)
    path = tmp_path / "cases.jsonl"
    writer = CaseLogWriter(path)
    for r in _run_cycles(core, cid, [b"(tackle 30 on)\0"]):
        if hasattr(r, "step"):
            writer.write_case(core.case_record(r))
    writer.close()
    lines = path.read_text().splitlines()
    assert lines[0].startswith('{"kind":"caselog","format":"rcss-fakeserver/caselog"')
    old = tmp_path / "old.jsonl"
    old.write_text("\n".join(lines[1:]) + "\n")
    (case,) = read_caselog(old).cases
    assert case.action == Action("tackle", (30.0, 1.0))
    # a restart appends, without a second header
    CaseLogWriter(path).close()
    assert path.read_text().count('"kind":"caselog"') == 1


def test_a_long_feed_holds_its_problems_as_lines_and_prepares_only_near_its_step(tmp_path):
    """Issue #12's memory: a fed sequence is held as its JSON lines, what the wire needs is
    made for a window ahead and let go behind, and a finished feed keeps its summary only;
    what is presented and logged is the same as from the problems themselves."""
    from fakeserver.core.feeding import FORGET_EVERY, KEEP_BEHIND, PREPARE_AHEAD
    from sequences.cases.seqfile import CompactProblems, read_sequences, write_sequences

    n = PREPARE_AHEAD + 3 * FORGET_EVERY + 5
    path = tmp_path / "long.jsonl"
    write_sequences(path, [numbered_sequence(n, "long")])
    (seq,) = read_sequences(path, compact=True)
    (plain,) = read_sequences(path)
    assert isinstance(seq.problems, CompactProblems) and len(seq.problems) == n
    assert tuple(seq.problems) == plain.problems  # decoded again, the same problems
    core = ServerCore()
    cid = _connect(core)
    feed = core.queue.new(seq, str(path), None)
    feed.prepare({19})
    assert len(feed._json) == PREPARE_AHEAD  # a window, not the whole feed
    core.queue.enqueue(feed)
    records, most = [], 0
    for k in range(n + 1):
        records += core.begin_cycle(k).records
        core.receive_dedicated(cid, ADDR, b"(dash 1)\0")
        made = {key[0] for key in feed._tails} | set(feed._bodies)
        most = max(most, len(made))
        # nothing is kept far behind the step presented
        assert all(step >= feed.step - 1 - KEEP_BEHIND - FORGET_EVERY for step in made)
        cases = [core.case_record(r) for r in records if hasattr(r, "step")]
    assert most <= PREPARE_AHEAD + FORGET_EVERY + KEEP_BEHIND + 2
    assert [c.problem for c in cases] == list(plain.problems)
    assert feed.state is FeedState.DONE
    core.queue.retire(feed.number)
    assert feed.problems == () and feed.summary()["problems"] == n and not feed._tails


def test_a_file_of_many_sequences_is_decoded_up_to_the_budget_and_held_as_lines_past_it(tmp_path):
    """A campaign's one file of thousands of sequences: its first sequences until the budget
    of decoded problems is reached, the rest as lines; the same problems either way."""
    from sequences.cases.seqfile import CompactProblems, read_sequences, write_sequences

    path = tmp_path / "many.jsonl"
    write_sequences(path, [numbered_sequence(10, f"s{k}") for k in range(8)])
    plain = read_sequences(path)
    for budget, decoded in ((0, 0), (1, 1), (10, 1), (11, 2), (35, 4), (80, 8), (10**6, 8)):
        seqs = read_sequences(path, budget)
        held = [not isinstance(s.problems, CompactProblems) for s in seqs]
        assert held == [True] * decoded + [False] * (8 - decoded), budget
        assert [tuple(s.problems) for s in seqs] == [s.problems for s in plain]
    assert not any(isinstance(s.problems, CompactProblems) for s in read_sequences(path, False))
    assert all(isinstance(s.problems, CompactProblems) for s in read_sequences(path, True))


def test_the_case_log_fsyncs_off_the_callers_thread_and_loses_nothing(tmp_path):
    """#12: the daemon's loop flushes each record and asks for the fsync without waiting; a
    thread of the writer's makes it, and closing waits for it."""
    import threading

    from sequences.cases.caselog import ClientRef, SequenceEndRecord

    path = tmp_path / "cases.jsonl"
    writer = CaseLogWriter(path)
    ref = ClientRef("T", 1, "l", 19)
    for k in range(50):
        writer.write_end(SequenceEndRecord(f"s{k}", k, True, 1, 1, ref))
        writer.sync(wait=False)
        # each record is in the file (flushed) as soon as it was written
        assert path.read_text().count('"kind":"sequence_end"') == k + 1
    assert any(t.name == "caselog-fsync" for t in threading.enumerate())
    syncer = writer._syncer
    writer.close()
    assert syncer.done >= 1 and not syncer._thread.is_alive()
    assert len(read_caselog(path).ends) == 50


@pytest.mark.parametrize("clock", [True, False])
def test_an_observed_games_setup_keeps_the_daemons_clock(clock):
    """Issue #17: on the synch clock an expert given the recorded game's setup (synch_mode 0)
    never answered (think) with (done); the setup's other parameters are the game's."""
    from fakeserver.core.options import parse_rcss_options

    core = ServerCore(options=parse_rcss_options([f"server::synch_mode={str(clock).lower()}"]))
    cid = _connect(core)
    game = {"server_params": {"synch_mode": not clock, "half_time": 150}}
    from fakeserver.core.admission import init_messages

    c = core.clients[cid]
    text = init_messages(c.conn, c.slot.version, core.options, core.player_types, game)[0].decode()
    assert f"(synch_mode {int(clock)})" in text
    assert "(half_time 150)" in text


@settings(max_examples=300, deadline=None)
@given(
    st.booleans(),
    st.lists(
        st.tuples(
            st.sampled_from(["feed", "take", "finish"]),
            st.sampled_from([None, ("A", 1), ("A", 2)]),
            st.sampled_from([None, 1, 2]),  # the observed player's unum (side l)
        ),
        max_size=60,
    ),
)
def test_the_queue_gives_each_client_its_feed_as_a_scan_of_every_feed_would(by_place, ops):
    """Addressed feeds first; then, by place (as observed), the first feed of the client's
    observed place or of none; else the first feed: as a walk over every feed finds it."""
    from fakeserver.core.feeding import FeedQueue, FeedState, place_of

    def scan(queue, team, unum):  # the rule, walking every feed
        for f in queue.feeds:
            if f.state is FeedState.QUEUED and f.to == (team, unum):
                return f
        return next(
            (
                f
                for f in queue.feeds
                if f.state is FeedState.QUEUED
                and f.to is None
                and (not by_place or place_of(f) in (None, ("l", unum)))
            ),
            None,
        )

    queue = FeedQueue(by_place=by_place)
    running = []
    for n, (op, who, observed) in enumerate(ops):
        if op == "feed":
            seq = numbered_sequence(1, f"s{n}", side="l", unum=observed)
            queue.enqueue(queue.new(seq, "t", who))
        elif op == "take" and who is not None:
            want = scan(queue, *who)
            got = queue.take_for(*who, "l")
            assert got is want
            if got is not None:
                queue.start(got, 1)
                running.append(got)
        elif op == "finish" and running:
            running.pop(0).transition("finish")
        assert queue.all_finished() == all(f.state.finished for f in queue.feeds)
        if by_place:  # what waits at each place, in the order first fed
            waiting = [f for f in queue.feeds if f.state is FeedState.QUEUED and f.to is None and place_of(f)]
            assert [(d.place, d.feeds, d.first) for d in queue.demand()] == [
                (p, sum(place_of(f) == p for f in waiting), next(f.number for f in waiting if place_of(f) == p))
                for p in dict.fromkeys(place_of(f) for f in waiting)
            ]
    for who in (("A", 1), ("A", 2), ("B", 9)):
        assert queue.take_for(*who, "l") is scan(queue, *who)
    for f in queue.feeds:
        assert queue.by_id(f.id) == [f]


@pytest.mark.parametrize("before", [0, 3])
def test_with_a_settling_cycle_a_new_client_is_shown_one_idle_cycle_first(before):
    from fakeserver.core.servercore import SequenceStarted

    core = ServerCore(settle_cycles=1)
    for k in range(before):  # cycles run before it connects (none: it connects first)
        core.begin_cycle(k)
    cid = _connect(core)
    _feed(core)
    k = before
    first = core.begin_cycle(k)  # its first whole cycle: idle, what it sends now runs first
    assert not any(isinstance(n, SequenceStarted) for n in first.notes)
    assert core.clients[cid].presenting is None
    core.receive_dedicated(cid, ADDR, b"(change_view narrow)\0")
    second = core.begin_cycle(k + 1)
    assert [n.client for n in second.notes if isinstance(n, SequenceStarted)] == [cid]
    assert core.clients[cid].session.view_width == "narrow"  # before its first problem
    plain = ServerCore()  # without: the sequence starts in the client's first cycle
    cid2 = _connect(plain)
    _feed(plain)
    assert [n.client for n in plain.begin_cycle(0).notes if isinstance(n, SequenceStarted)] == [cid2]


def test_the_synch_barrier_waits_only_for_clients_sent_the_cycles_think():
    core = ServerCore()
    a = _connect(core)
    core.begin_cycle(0)
    core.think(a)
    b = _connect(core, addr=("127.0.0.1", 40002))  # came while the cycle waited for (done)
    assert core.waiting_for_done() == [a] and not core.all_done()
    core.receive_dedicated(a, ADDR, b"(done)\0")
    assert core.all_done() and core.waiting_for_done() == []  # b got no (think) to answer
    core.begin_cycle(1)
    core.think(a)
    core.think(b)
    assert sorted(core.waiting_for_done()) == sorted([a, b])  # from its first whole cycle on
