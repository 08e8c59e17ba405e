"""Compiled problems (``fakeserver.core.compiled``): what a compiled feed puts on the wire is
what the codec makes of the decoded problem, for every protocol version and the recorded
problems of every shared trace; a daemon compiling in a worker process presents the same."""

from __future__ import annotations

import json

import attrs
import pytest
import trio
from hypothesis import given, settings
from hypothesis import strategies as st

from fakeserver.bridge.importer import import_any
from fakeserver.bridge.render import see_tail, sense_body_event
from fakeserver.core.compiled import CompiledProblems, compile_text, facts_of
from fakeserver.core.servercore import Opened, ServerCore
from fakeserver.daemon.compiling import Compiler
from fakeserver.protocol import ClientConnection, Init, SenseBodyTemplate
from sequences.cases.case import CaseBase
from sequences.cases.problem import Sequence
from sequences.cases.seqfile import read_sequence_text, sequence_to_lines
from sequences.connecting.build import episode_stretch

from paths import DATA

TRACES = ("helios_base_l_7.jsonl.gz", "orca_l_7.jsonl.gz", "trilearn_l_7.jsonl.gz")
VERSIONS = tuple(range(1, 20))


def _game_text(name: str, first: int = 0, count: int = 400) -> str:
    cb, _ = import_any([str(DATA / name)])
    e = cb.episodes[0]
    cases = e.cases[first : first + count]
    seq = episode_stretch(CaseBase((e,)), e.id, cases[0].time, cases[-1].time)
    return "\n".join(sequence_to_lines(seq))


@pytest.fixture(scope="module")
def games() -> dict[str, tuple]:
    """Each trace's first 400 recorded problems: decoded, and compiled for every version."""
    out = {}
    for name in TRACES:
        text = _game_text(name)
        decoded = read_sequence_text(text, name)[0].problems
        compiled = compile_text(text, name, VERSIONS)[0].problems
        out[name] = (decoded, compiled)
    return out


def test_the_games_hold_every_kind_of_recorded_problem(games):
    kinds = set()
    for decoded, _ in games.values():
        for p in decoded:
            kinds.add("see" if p.scene.objects is not None else "no see")
            kinds |= {"hear" for _ in p.scene.heard[:1]}
            kinds |= {"stopped"} if p.clock_stopped else set()
            kinds |= {"kick"} if p.answer is not None and p.answer.name == "kick" else set()
            kinds |= {"mode " + p.play_mode}
    assert {"see", "no see", "hear", "stopped", "kick", "mode play_on"} <= kinds


@settings(max_examples=300, deadline=None)
@given(
    trace=st.sampled_from(TRACES),
    version=st.sampled_from(VERSIONS),
    where=st.floats(0, 1, exclude_max=True),
)
def test_a_compiled_problem_is_the_codecs_own_output(games, trace, version, where):
    decoded, compiled = games[trace]
    i = int(where * len(decoded))
    p = decoded[i]
    assert isinstance(compiled, CompiledProblems) and len(compiled) == len(decoded)
    want_tail = None if p.scene.objects is None else see_tail(p.scene.objects, version)
    assert compiled.tail(i, version) == want_tail
    want_template = SenseBodyTemplate.of(sense_body_event(0, p.scene.body), version)
    assert compiled.template(i, version) == want_template
    following = decoded[i + 1] if i + 1 < len(decoded) else None
    assert compiled.facts(i) == facts_of(p, following)
    assert compiled.answer(i) == p.answer
    assert json.loads(compiled.line(i)) == json.loads(sequence_to_lines_one(decoded, i))
    assert compiled[i] == p  # decoded again from its line, for what is not compiled


def sequence_to_lines_one(problems, i) -> str:
    from sequences.cases.seqfile import problem_to_json

    return json.dumps(problem_to_json(problems[i], i))


def _present(text: str, version: int, compiled: bool, cycles: int) -> tuple[list, list]:
    """Every datagram a core sends one client of ``version`` over ``cycles`` cycles, and the
    case records, with the sequence fed decoded or compiled (for v19 only: the other
    versions fall back to making their texts from the decoded problem)."""
    core = ServerCore()
    addr = ("127.0.0.1", 41000)
    got = core.receive_init_port(addr, ClientConnection(version).send(Init("A", float(version))))
    cid = next(o.client for o in got.outputs if isinstance(o, Opened))
    seq = compile_text(text, "<t>", {19})[0] if compiled else read_sequence_text(text, "<t>")[0]
    feed = core.queue.new(seq, "t", None)
    feed.prepare({version})
    core.queue.enqueue(feed)
    sends, records = [], []
    answers = (
        b"(dash 50)\0",
        b"(kick 20 10)\0",
        b"(turn 30)\0",
        b"(change_view wide)\0",
        b"(change_view normal low)\0",  # a low-quality see: made from the decoded problem
        b"(dash 20)\0",
        b"(change_view normal high)\0",
    )
    for k in range(cycles):
        cycle = core.begin_cycle(k, 0.0)
        sends += [s.data for s in cycle.sends]
        for _offset, c, kind, index in cycle.later:
            m = core.later_message(c, kind, index)
            sends.append(None if m is None else m.data)
        # the lines the daemon writes: from a compiled feed's texts, or from decoded problems
        records += [json.loads(line) for kind, line in core.record_lines(cycle.records) if kind == "case"]
        core.receive_dedicated(cid, addr, answers[k % len(answers)])
    return sends, records


@pytest.mark.parametrize("version", [3, 7, 8, 12, 13, 18, 19])
@pytest.mark.parametrize("trace", TRACES)
def test_a_compiled_feed_puts_the_same_bytes_on_the_wire(trace, version):
    text = _game_text(trace, 100, 150)
    want = _present(text, version, False, 160)
    got = _present(text, version, True, 160)
    assert got[0] == want[0]
    assert got[1] == want[1] and len(got[1]) >= 150


async def test_a_worker_process_compiles_what_is_fed_and_says_what_is_wrong(tmp_path):
    text = _game_text(TRACES[0], 0, 50)
    good = tmp_path / "seq.jsonl"
    good.write_text(text)
    bad = tmp_path / "bad.jsonl"
    lines = text.splitlines()
    lines[3] = lines[3].replace('"stamina":8000.0', '"stamina":"full"')
    bad.write_text("\n".join(lines))
    compiler = Compiler(1)
    try:
        with trio.fail_after(60):
            seqs = await compiler.read(path=str(good), source=str(good), versions={19})
            assert isinstance(seqs[0].problems, CompiledProblems)
            assert seqs[0].problems.facts(7) == compile_text(text, "x", {19})[0].problems.facts(7)
            with pytest.raises(ValueError, match=r"bad\.jsonl:4: .*stamina"):
                await compiler.read(path=str(bad), source=str(bad), versions={19})
            with pytest.raises(ValueError, match=r"missing\.jsonl: cannot read"):
                missing = str(tmp_path / "missing.jsonl")
                await compiler.read(path=missing, source=missing, versions={19})
    finally:
        compiler.close()


@given(st.lists(st.text(max_size=40), max_size=300), st.data())
def test_packed_texts_give_back_every_text_in_any_order(texts, data):
    import pickle

    from fakeserver.core.compiled import PackedTexts

    order = data.draw(st.permutations(range(len(texts))))
    maybe = [t if i % 3 else None for i, t in enumerate(texts)]
    for some in (texts, maybe):
        packed = pickle.loads(pickle.dumps(PackedTexts.of(some)))  # as from a worker
        assert [packed[i] for i in order] == [some[i] for i in order]


async def test_a_killed_worker_fails_that_feed_in_one_line_and_the_next_feed_gets_a_new_one(tmp_path):
    import os
    import signal

    good = tmp_path / "seq.jsonl"
    text = _game_text(TRACES[0], 0, 20)
    good.write_text(text)
    compiler = Compiler(1)
    try:
        with trio.fail_after(60):
            await compiler.read(path=str(good), source=str(good), versions={19})
            for pid in list(compiler._pool._processes):
                os.kill(pid, signal.SIGKILL)
            with pytest.raises(ValueError, match="worker process died"):
                await compiler.read(path=str(good), source=str(good), versions={19})
            seqs = await compiler.read(path=str(good), source=str(good), versions={19})
            assert len(seqs[0].problems) == len(read_sequence_text(text)[0].problems) > 0
    finally:
        compiler.close()


def test_a_compiling_worker_exits_when_its_daemon_is_killed(tmp_path, daemon):
    import os
    import signal
    import subprocess
    import time

    seq = tmp_path / "seq.jsonl"
    seq.write_text(_game_text(TRACES[0], 0, 20))
    server = daemon(["--case-log", str(tmp_path / "c.jsonl"), "--sequences", str(seq)], cwd=tmp_path)
    process = server.process

    def workers() -> list[int]:
        out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(process.pid)], capture_output=True, text=True)
        return [int(x) for x in out.stdout.split()]

    try:
        deadline = time.monotonic() + 60
        while not workers() and time.monotonic() < deadline:
            time.sleep(0.1)
        pids = workers()
        assert pids, "the daemon started no compiling worker"
    finally:
        process.send_signal(signal.SIGKILL)
        process.wait(timeout=10)
    deadline = time.monotonic() + 10
    alive = pids
    while alive and time.monotonic() < deadline:
        time.sleep(0.1)
        alive = [p for p in pids if _alive(p)]
    for p in alive:
        os.kill(p, signal.SIGKILL)
    assert not alive, "a compiling worker outlived its daemon"


def _alive(pid: int) -> bool:
    import os

    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # an exited child of init may linger as a zombie for a moment
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(") ", 1)[1][0] != "Z"
    except OSError:
        return False


def _compiled_file(tmp_path, pieces: int = 3):
    """The helios game's first 150 problems as ``pieces`` sequences, written as a sequence
    file and compiled from the same objects and lines (as a campaign does)."""
    from fakeserver.core.compiled import compile_sequences, write_compiled

    text = _game_text(TRACES[0], 100, 150)
    (seq,) = read_sequence_text(text, "<t>")
    n = len(seq.problems) // pieces
    seqs = [
        Sequence(attrs.evolve(seq.header, id=f"part-{k}"), seq.problems[k * n : (k + 1) * n])
        for k in range(pieces)
    ]
    lines = [list(sequence_to_lines(s)) for s in seqs]
    path = tmp_path / "s.compiled"
    write_compiled(path, compile_sequences([(s, ls[1:]) for s, ls in zip(seqs, lines, strict=True)], "s.jsonl", ()))
    return path, "\n".join(line for ls in lines for line in ls)


def test_a_compiled_file_holds_what_compiling_its_sequence_file_makes(tmp_path):
    """Compiled from the objects and read back from its file, every problem of every
    sequence is what compiling the JSON file makes: facts, answer, see text and
    sense_body template for the versions that share the header's texts, its line."""
    from fakeserver.core.compiled import read_compiled

    path, text = _compiled_file(tmp_path)
    from_file = read_compiled(path)
    from_text = compile_text(text, "s.jsonl", {18})
    assert [s.header for s in from_file] == [s.header for s in from_text]
    for a, b in zip(from_file, from_text, strict=True):
        assert len(a.problems) == len(b.problems) > 40
        assert a.problems.versions == b.problems.versions == {18, 19}  # 18 and 19 get the same texts
        for i in range(len(a.problems)):
            assert a.problems.facts(i) == b.problems.facts(i)
            assert a.problems.answer(i) == b.problems.answer(i)
            assert a.problems.answer_json(i) == b.problems.answer_json(i)
            assert a.problems.line(i) == b.problems.line(i)
            for v in (18, 19):
                assert a.problems.tail(i, v) == b.problems.tail(i, v)
                assert a.problems.template(i, v) == b.problems.template(i, v)
        assert tuple(a.problems) == tuple(b.problems)


def test_a_compiled_file_fed_whole_puts_the_same_bytes_on_the_wire(tmp_path):
    from fakeserver.core.compiled import read_compiled

    path, text = _compiled_file(tmp_path, pieces=1)
    core = {}
    for name, seqs in (("file", read_compiled(path)), ("text", compile_text(text, "s.jsonl", {19}))):
        c = ServerCore()
        addr = ("127.0.0.1", 41000)
        got = c.receive_init_port(addr, ClientConnection(19).send(Init("A", 19.0)))
        cid = next(o.client for o in got.outputs if isinstance(o, Opened))
        c.queue.enqueue(c.queue.new(seqs[0], name, None))
        out = []
        for k in range(60):
            cycle = c.begin_cycle(k, 0.0)
            out += [s.data for s in cycle.sends]
            out += [line for _kind, line in c.record_lines(cycle.records)]
            c.receive_dedicated(cid, addr, b"(dash 50)\0")
        core[name] = out
    assert core["file"] == core["text"]


@pytest.fixture(scope="module")
def compiled_bytes(tmp_path_factory) -> bytes:
    path, _ = _compiled_file(tmp_path_factory.mktemp("compiled"), pieces=2)
    return path.read_bytes()


@settings(max_examples=150, deadline=None)
@given(st.data())
def test_a_damaged_compiled_file_is_one_error_naming_it(tmp_path_factory, compiled_bytes, data):
    """A compiled file cut short, with a byte changed, or with its first line rewritten
    (its buffers' checksums then still match) is refused with one SequenceFileError naming
    it, or read whole; never another exception, never a problem that fails when asked."""
    from fakeserver.core.compiled import read_compiled
    from sequences.cases.textfiles import SequenceFileError

    tmp = tmp_path_factory.mktemp("damaged")
    raw = bytearray(compiled_bytes)
    head_end = raw.index(b"\n")
    how = data.draw(st.sampled_from(["cut", "flip", "head"]))
    if how == "cut":
        raw = raw[: data.draw(st.integers(0, len(raw) - 1))]
    elif how == "flip":
        i = data.draw(st.integers(0, len(raw) - 1))
        raw[i] ^= data.draw(st.integers(1, 255))
    else:  # a field of the first line made something else, as JSON
        head = json.loads(raw[:head_end])
        key = data.draw(st.sampled_from(["problems", "modes", "versions", "extras", "sequences", "buffers", "format_version"]))
        head[key] = data.draw(st.sampled_from([None, -1, 0, 10**6, "x", [], {}, [["a"]], {"18": 99}]))
        raw = bytearray(json.dumps(head).encode()) + raw[head_end:]
    bad = tmp / "bad.compiled"
    bad.write_bytes(bytes(raw))
    try:
        seqs = read_compiled(bad)
    except SequenceFileError as exc:
        assert str(bad) in str(exc)
        return
    for s in seqs:  # read whole (a byte of a header's text changed, say): every part readable
        for i in range(len(s.problems)):
            s.problems.facts(i)
            s.problems.line(i)
            s.problems.answer(i)
            for v in s.problems.versions:
                s.problems.tail(i, v)
                s.problems.template(i, v)
