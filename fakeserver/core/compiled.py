"""Problems compiled for the wire: what a client is sent for each problem of a sequence,
made once, ahead of its cycle, off the event loop.

For each protocol version asked, a problem's see text after the time (``(see T`` is the
slot the loop fills) and its sense_body template (the counters are the slots); for every
problem its checked JSON line (what the case log keeps of it) and the facts the loop needs
to present it (:class:`Facts`: time, play mode, role, the clock standing still, whether it
has a see, its recorded offsets, the ball's distance, whether a recorded kick ran, its
hears) and its known answer. The texts are made by the codec itself (:func:`~.feeding.see_tail`,
:meth:`SenseBodyTemplate.of`): compiling changes when they are made, never what they are.

One compile (a fed file's sequences, or a campaign's) is one :class:`CompiledStore`: a few
large buffers (:class:`PackedTexts`, plain arrays of numbers) for every problem of every
sequence; each sequence's problems are a view of it (:class:`CompiledProblems`), so 7,500
sequences of 150,000 problems are a handful of buffers, which cross a process boundary as
fast as memory copies and which the garbage collector never walks.

Made two ways, to the same store:

* from a sequence file's text (:func:`compile_text`, what a fed file goes through in the
  daemon's worker processes, :mod:`fakeserver.daemon.compiling`): read and checked line by
  line, then compiled;
* from sequences already made, with their lines (:func:`compile_sequences`: a campaign
  compiles the trials it designed, without reading back the file it wrote), and written to
  a file (:func:`write_compiled`, ``*.compiled``) that the daemon takes whole
  (:func:`read_compiled`: ``{"op": "feed", "compiled": PATH}``): every buffer's size and
  checksum, every block unpacked, every name and index checked as it is read, one error
  naming the file and what is wrong.

A version not compiled, or a low-quality see, is made from the decoded problem on first use,
as for a feed held as lines.
"""

from __future__ import annotations

import array
import itertools
import json
import zlib
from pathlib import Path

import attrs
import orjson

from sequences.cases.problem import ROLES, Action, Problem, Sequence
from sequences.cases.scene import Heard
from sequences.cases.scene_json import action_line, heard_to_json, non_finite
from sequences.cases.seqfile import (
    CompactProblems,
    Continued,
    SequenceFileError,
    Where,
    header_from_json,
    header_to_json,
    is_header_line,
    problem_from_line,
    read_sequence_text,
)
from sequences.cases.storage import atomic_output, describe_error

from ..bridge.render import see_tail, see_text_class, sense_body_event
from ..protocol import PLAY_MODES, SenseBodyTemplate
from ..protocol.sense_body import template_class

__all__ = [
    "Facts",
    "PackedTexts",
    "CompiledStore",
    "CompiledProblems",
    "StoreBuilder",
    "compile_text",
    "compile_sequences",
    "write_compiled",
    "read_compiled",
    "facts_of",
    "COMPILED_FORMAT",
    "PartPlan",
    "plan_parts",
    "compile_part",
    "join_parts",
]

_NAN = float("nan")

#: what a compiled file says it is, in its first line
COMPILED_FORMAT = "rcss-fakeserver/compiled"
COMPILED_VERSION = 2  # 2: the closed_loop flag


@attrs.frozen(slots=True)
class Facts:
    """What presenting a problem needs of it besides its texts."""

    time: int
    play_mode: str
    role: str
    clock_stopped: bool
    has_see: bool
    see_offset_ms: float | None
    cycle_ms: float | None
    since_init_ms: float | None
    answer_offset_ms: float | None
    ball_dist: float | None
    #: whether the observed player's kick ran on the real server (None: cannot say)
    kick_ran: bool | None
    heard: tuple[Heard, ...]
    #: a closed-loop step: shown from the observer the expert's commands moved
    #: (``Problem.world``; :mod:`sequences.connecting.closed`)
    closed_loop: bool = False


#: the numbers of a problem, one row of :attr:`CompiledStore.num` each (NaN where not given)
NUMBERS = ("time", "see_offset_ms", "cycle_ms", "since_init_ms", "answer_offset_ms", "ball_dist")
#: the flags of a problem, one row of :attr:`CompiledStore.flags` each
FLAGS = ("clock_stopped", "has_see", "kick_ran", "closed_loop")
#: each flag's place in a problem's row of :data:`FLAGS`
CLOCK_STOPPED, HAS_SEE, KICK_RAN, CLOSED_LOOP = (FLAGS.index(name) for name in FLAGS)
#: ``kick_ran``'s value in :attr:`CompiledStore.flags` where the recording cannot say
KICK_UNKNOWN = 2


def _ball_dist(problem: Problem) -> float | None:
    objs = problem.scene.objects or ()
    return next((o.dist for o in objs if o.kind == "ball" and o.dist is not None), None)


def _kick_ran(p: Problem, q: Problem | None) -> bool | None:
    """Whether the observed player's kick in ``p`` ran on the real server, where the
    recording says: its answer is a kick and the next problem ``q``, the next recorded
    cycle, has the kick counter (True: the counter went up)."""
    if q is None or p.answer is None or p.answer.name != "kick":
        return None
    if p.scene.body is None or q.scene.body is None:
        return None
    if q.time != p.time + 1 and not (q.clock_stopped and q.time == p.time):
        return None  # not the next recorded cycle
    before, after = dict(p.scene.body.counters), dict(q.scene.body.counters)
    if "kick" not in before or "kick" not in after:
        return None
    return after["kick"] > before["kick"]


def facts_of(problem: Problem, following: Problem | None) -> Facts:
    """A decoded problem's facts (``following``: the next problem of its sequence)."""
    return Facts(
        time=problem.time,
        play_mode=problem.play_mode,
        role=problem.role,
        clock_stopped=problem.clock_stopped,
        has_see=problem.scene.objects is not None,
        see_offset_ms=problem.see_offset_ms,
        cycle_ms=problem.cycle_ms,
        since_init_ms=problem.since_init_ms,
        answer_offset_ms=problem.answer_offset_ms,
        ball_dist=_ball_dist(problem),
        kick_ran=_kick_ran(problem, following),
        heard=problem.scene.heard,
        closed_loop=problem.world is not None,
    )


class PackedTexts:
    """Texts (or None), held zlib-compressed in blocks of :attr:`BLOCK` (the last block read
    kept unpacked): a store's lines, see texts, templates and answers, which the loop reads
    once a problem, in order (a recorded problem's JSON line is 1.6 KB, about 0.3 packed;
    unpacking a block costs under a microsecond a problem). Several readers may share the
    buffers (:meth:`reader`), each keeping its own unpacked block."""

    __slots__ = ("blocks", "offsets", "given", "_block", "_data")

    BLOCK = 64

    def __init__(self, blocks: tuple, offsets, given) -> None:
        self.blocks = blocks  # zlib-compressed, BLOCK texts each (bytes-like)
        self.offsets = offsets  # n + 1 integers: each text's start in the unpacked stream
        self.given = given  # n bytes: 1 where text i is given
        self._block = -1
        self._data = b""

    @classmethod
    def of(cls, texts: list[str | None]) -> PackedTexts:
        parts = [b"" if t is None else t.encode("utf-8") for t in texts]
        offsets = array.array("q", [0])
        offsets.extend(itertools.accumulate(len(p) for p in parts))
        n = cls.BLOCK
        blocks = tuple(zlib.compress(b"".join(parts[i : i + n]), 1) for i in range(0, len(parts), n))
        return cls(blocks, offsets, bytes(t is not None for t in texts))

    def reader(self) -> PackedTexts:
        """Another reader of the same buffers (its own unpacked block)."""
        return PackedTexts(self.blocks, self.offsets, self.given)

    def __getstate__(self):
        return self.blocks, self.offsets, self.given

    def __setstate__(self, state) -> None:
        self.blocks, self.offsets, self.given = state
        self._block, self._data = -1, b""

    def __len__(self) -> int:
        return len(self.given)

    def raw(self, i: int) -> bytes | None:
        if not self.given[i]:
            return None
        b = i // self.BLOCK
        if b != self._block:
            self._data, self._block = zlib.decompress(self.blocks[b]), b
        base = self.offsets[b * self.BLOCK]
        return self._data[self.offsets[i] - base : self.offsets[i + 1] - base]

    def __getitem__(self, i: int) -> str | None:
        raw = self.raw(i)
        return None if raw is None else raw.decode("utf-8")

    @property
    def nbytes(self) -> int:
        blocks = sum(len(b) for b in self.blocks)
        return blocks + len(self.offsets) * 8 + len(self.given)


#: a sense_body template's parts in one text (none of them holds this character)
_SEP = "\x1f"


def _template_text(t: SenseBodyTemplate) -> str:
    return _SEP.join((t.body, t.arm, str(t.tackle_expires), t.tail))


def _template_of(text: str, version: int) -> SenseBodyTemplate:
    body, arm, expires, tail = text.split(_SEP)
    return SenseBodyTemplate(version, body, arm, int(expires), tail)


@attrs.define(eq=False)
class CompiledStore:
    """Every problem of one compile, in order across its sequences: the texts packed
    (``lines``, ``answers``, ``heard``; ``tails`` and ``templates`` by protocol version,
    versions sent the same text sharing buffers), the numbers and flags in flat arrays
    (:data:`NUMBERS`, :data:`FLAGS` a row each), the play modes and roles as indexes into
    ``modes``, and each problem's line in the file it was read from (``first_line``)."""

    path: str
    first_line: object  # "q" integers, one a problem
    lines: PackedTexts
    num: object  # "d", len(NUMBERS) a problem
    flags: object  # bytes, len(FLAGS) a problem (kick_ran: KICK_UNKNOWN where unknown)
    modes: tuple
    mode: object  # "h": index into modes
    role: object  # "h": index into modes
    answers: PackedTexts  # the known answer's JSON, where given
    heard: PackedTexts  # the hears' JSON list, where any
    tails: dict  # version -> PackedTexts (normal quality)
    templates: dict  # version -> PackedTexts

    def __len__(self) -> int:
        return len(self.mode)

    @property
    def nbytes(self) -> int:
        """The bytes its buffers hold."""
        texts = [self.lines, self.answers, self.heard, *self.tails.values(), *self.templates.values()]
        texts = list({id(t.blocks): t for t in texts}.values())  # buffers shared by versions once
        arrays = (self.first_line, self.num, self.mode, self.role)
        return sum(t.nbytes for t in texts) + sum(memoryview(a).nbytes for a in arrays) + len(self.flags)


class CompiledProblems(CompactProblems):
    """One sequence's problems of a :class:`CompiledStore` (``lo``: its first problem's
    index there, ``n`` of them): as a sequence, the decoded problems (from their lines, the
    last few kept); :meth:`facts`, :meth:`answer`, :meth:`answer_json`, :meth:`tail`,
    :meth:`template` and :meth:`line` without decoding anything."""

    __slots__ = ("_store", "_lo", "_n", "_answers", "_heard", "_tails", "_templates", "_recent_facts")

    _W = len(NUMBERS)
    _F = len(FLAGS)

    def __init__(self, store: CompiledStore, lo: int, n: int) -> None:
        self._store, self._lo, self._n = store, lo, n
        self._path = store.path
        # each view reads with readers of its own (their unpacked block is theirs: 22
        # clients presenting 22 sequences of one store do not unpack each other's blocks)
        self._lines = store.lines.reader()
        self._answers = store.answers.reader()
        self._heard = store.heard.reader()
        self._tails = {v: t.reader() for v, t in store.tails.items()}
        self._templates = {v: t.reader() for v, t in store.templates.items()}
        self._first_line = memoryview(store.first_line)[lo : lo + n]
        self._recent: dict[int, Problem] = {}
        self._recent_facts: dict[int, Facts] = {}

    def __len__(self) -> int:
        return self._n

    def __getstate__(self):
        return self._store, self._lo, self._n

    def __setstate__(self, state) -> None:
        self.__init__(*state)

    def __hash__(self) -> int:
        return hash((id(self._store), self._lo, self._n))

    def __repr__(self) -> str:
        return f"CompiledProblems({self._n} problems from {self._path})"

    @property
    def store(self) -> CompiledStore:
        return self._store

    @property
    def span(self) -> tuple[int, int]:
        """(first problem's index in the store, problems)."""
        return self._lo, self._n

    @property
    def versions(self) -> frozenset[int]:
        return frozenset(self._tails)

    def raw_line(self, i: int) -> bytes:
        return self._lines.raw(self._lo + i)

    def facts(self, i: int) -> Facts:
        f = self._recent_facts.get(i)
        if f is not None:
            return f
        s, j = self._store, self._lo + i
        w, fl = self._W, self._F
        time, see_off, cycle_ms, since, ans_off, ball = s.num[w * j : w * j + w]
        flags = s.flags
        kick = flags[fl * j + KICK_RAN]
        heard = ()
        raw = self._heard.raw(j)
        if raw is not None:  # written by the compiler from checked values: no checks again
            heard = tuple(Heard(**h) for h in orjson.loads(raw))
        modes = s.modes
        f = Facts(
            time=int(time),
            play_mode=modes[s.mode[j]],
            role=modes[s.role[j]],
            clock_stopped=flags[fl * j + CLOCK_STOPPED] == 1,
            has_see=flags[fl * j + HAS_SEE] == 1,
            see_offset_ms=None if see_off != see_off else see_off,  # NaN: not given
            cycle_ms=None if cycle_ms != cycle_ms else cycle_ms,
            since_init_ms=None if since != since else since,
            answer_offset_ms=None if ans_off != ans_off else ans_off,
            ball_dist=None if ball != ball else ball,
            kick_ran=None if kick == KICK_UNKNOWN else kick == 1,
            heard=heard,
            closed_loop=flags[fl * j + CLOSED_LOOP] == 1,
        )
        if len(self._recent_facts) >= self._KEEP:
            del self._recent_facts[next(iter(self._recent_facts))]
        self._recent_facts[i] = f
        return f

    def answer(self, i: int) -> Action | None:
        """The known answer of problem ``i`` (the observed player's action), or None."""
        raw = self._answers.raw(self._lo + i)
        if raw is None:
            return None
        a = orjson.loads(raw)
        return Action(
            a["name"],
            tuple(non_finite(x) if type(x) is str else float(x) for x in a["args"]),
            tuple((n, tuple(xs)) for n, xs in a.get("others", ())),
        )

    def answer_json(self, i: int) -> str | None:
        """The known answer's JSON text as compiled (``action_line``'s text), or None."""
        raw = self._answers.raw(self._lo + i)
        return None if raw is None else raw.decode("utf-8")

    def tail(self, i: int, version: int) -> str | None:
        """The see text after the time for ``version`` (None: no see); KeyError where the
        version was not compiled."""
        return self._tails[version][self._lo + i]

    def template(self, i: int, version: int) -> SenseBodyTemplate:
        """The sense_body template for ``version``; KeyError where it was not compiled."""
        return _template_of(self._templates[version][self._lo + i], version)

    @property
    def nbytes(self) -> int:
        """The bytes of its store's buffers (shared with the store's other sequences)."""
        return self._store.nbytes


class StoreBuilder:
    """Compiles problems, sequence after sequence, into one :class:`CompiledStore` for the
    protocol versions asked: :meth:`begin` a sequence, :meth:`add` each problem with its
    checked line, :meth:`end` it (its span), :meth:`finish` the store."""

    def __init__(self, path: str, versions) -> None:
        self.path = path
        wanted = set(versions) or {19}
        # every version sent the same texts as one asked for comes free (its buffers are
        # those of the one asked for): a campaign compiled for its observed player's 18
        # serves an expert that speaks 19 without decoding a problem
        self.versions = [
            v
            for v in range(1, 20)
            if any(see_text_class(v) == see_text_class(w) and template_class(v) == template_class(w) for w in wanted)
        ]
        self._lines: list[str] = []
        self._first_line: list[int] = []
        self._num: list[tuple] = []
        self._flags: list[list] = []
        self._mode: list[str] = []
        self._role: list[str] = []
        self._answers: list[str | None] = []
        self._heard: list[str | None] = []
        # versions sent the same text are compiled once (a class each, its lowest version)
        self._see_of = {v: see_text_class(v) for v in self.versions}
        self._body_of = {v: template_class(v) for v in self.versions}
        self._tails: dict[int, list] = {k: [] for k in set(self._see_of.values())}
        self._templates: dict[int, list] = {k: [] for k in set(self._body_of.values())}
        self._see_version = {k: min(v for v in self.versions if self._see_of[v] == k) for k in self._tails}
        self._body_version = {k: min(v for v in self.versions if self._body_of[v] == k) for k in self._templates}
        self._last: Problem | None = None
        self._lo = 0
        #: the texts made of a scene's objects and of its body sense, by the object (each
        #: kept: an id is not taken again while it lives): a campaign shows one case in
        #: several conditions, the same objects each time
        self._seen: dict[int, tuple] = {}
        self._bodies: dict[int, tuple] = {}

    def begin(self) -> None:
        """A new sequence: its first problem is the next added."""
        self._last = None
        self._lo = len(self._lines)

    def add(self, lineno: int, line: str, problem: Problem) -> None:
        if self._last is not None:
            ran = _kick_ran(self._last, problem)
            if ran is not None:
                self._flags[-1][KICK_RAN] = int(ran)
        self._last = problem
        self._lines.append(line)
        self._first_line.append(lineno)
        self._num.append(
            tuple(
                _NAN if x is None else x
                for x in (
                    problem.time,
                    problem.see_offset_ms,
                    problem.cycle_ms,
                    problem.since_init_ms,
                    problem.answer_offset_ms,
                    _ball_dist(problem),
                )
            )
        )
        objects = problem.scene.objects
        row = [0] * len(FLAGS)
        row[CLOCK_STOPPED], row[HAS_SEE], row[KICK_RAN] = problem.clock_stopped, objects is not None, KICK_UNKNOWN
        row[CLOSED_LOOP] = problem.world is not None
        self._flags.append(row)
        self._mode.append(problem.play_mode)
        self._role.append(problem.role)
        answer = problem.answer
        self._answers.append(None if answer is None else action_line(answer))
        heard = [heard_to_json(h) for h in problem.scene.heard]
        self._heard.append(json.dumps(heard, separators=(",", ":")) if heard else None)
        made = self._seen.get(id(objects))
        if made is None:
            tails = {k: None if objects is None else see_tail(objects, v) for k, v in self._see_version.items()}
            made = self._seen[id(objects)] = (objects, tails)
        for k, tail in made[1].items():
            self._tails[k].append(tail)
        body = problem.scene.body
        made = self._bodies.get(id(body))
        if made is None:
            event = sense_body_event(0, body)
            texts = {k: _template_text(SenseBodyTemplate.of(event, v)) for k, v in self._body_version.items()}
            made = self._bodies[id(body)] = (body, texts)
        for k, text in made[1].items():
            self._templates[k].append(text)

    def look_ahead(self, following: Problem) -> None:
        """The problem after the last one added, in the same sequence, compiled elsewhere
        (the next part of a file): the last one's kick outcome is read from it."""
        if self._last is not None:
            ran = _kick_ran(self._last, following)
            if ran is not None:
                self._flags[-1][KICK_RAN] = int(ran)

    def end(self) -> tuple[int, int]:
        """The sequence's span: (its first problem's index in the store, problems)."""
        return self._lo, len(self._lines) - self._lo

    def finish(self) -> CompiledStore:
        names = tuple(dict.fromkeys([*self._mode, *self._role]))
        index = {n: i for i, n in enumerate(names)}
        return CompiledStore(
            self.path,
            array.array("q", self._first_line),
            PackedTexts.of(self._lines),
            array.array("d", itertools.chain.from_iterable(self._num)),
            bytes(int(x) for x in itertools.chain.from_iterable(self._flags)),
            names,
            array.array("h", [index[m] for m in self._mode]),
            array.array("h", [index[r] for r in self._role]),
            PackedTexts.of(self._answers),
            PackedTexts.of(self._heard),
            _by_version(self._see_of, self._tails),
            _by_version(self._body_of, self._templates),
        )


def _by_version(class_of: dict, texts: dict) -> dict:
    """Each version's packed texts: one set of buffers a class."""
    packed = {k: PackedTexts.of(t) for k, t in texts.items()}
    return {v: packed[k] for v, k in class_of.items()}


def _header_versions(text: str) -> set[int]:
    """The observed players' protocol versions the header lines of a sequence file name."""
    out = set()
    for raw in text.splitlines():
        if is_header_line(raw):
            try:
                v = orjson.loads(raw).get("version")
            except orjson.JSONDecodeError:
                continue  # the reader says what is wrong with it
            if isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= 19:
                out.add(v)
    return out


def compile_text(text: str, path: str, versions) -> list[Sequence]:
    """A sequence file's text read, checked and compiled for ``versions`` and the
    sequences' observed players' versions: its sequences, each holding
    :class:`CompiledProblems` of one store. Bad input raises
    :class:`~sequences.cases.textfiles.SequenceFileError` naming the file, line and field, as
    :func:`~sequences.cases.seqfile.read_sequence_text` does."""
    builder = StoreBuilder(path, set(versions) | _header_versions(text))

    read = read_sequence_text(text, path, compact=True, compiler=_compiler_of(builder))
    store = builder.finish()
    return [attrs.evolve(s, problems=CompiledProblems(store, *s.problems)) for s in read]


def _compiler_of(builder: StoreBuilder):
    """What the sequence reader is given to compile each sequence it reads into
    ``builder``: made with the sequence's header, given each problem, finished at its end."""

    class _Part:
        def __init__(self, _header) -> None:
            builder.begin()

        def add(self, lineno: int, line: str, problem: Problem) -> None:
            builder.add(lineno, line, problem)

        def finish(self):
            return builder.end()

    return _Part


def compile_sequences(sequences, path: str, versions) -> list[Sequence]:
    """Sequences already made compiled (a campaign's trials, with no file read back):
    ``sequences`` gives (sequence, its problems' lines, as ``sequence_to_lines`` writes
    them); ``path`` names the file they were written to (for messages)."""
    sequences = list(sequences)
    versions = set(versions) | {s.header.version for s, _ in sequences if s.header.version is not None}
    builder = StoreBuilder(path, versions)
    spans = []
    lineno = 0
    for seq, lines in sequences:
        builder.begin()
        lineno += 1  # its header line
        for problem, line in zip(seq.problems, lines, strict=True):
            lineno += 1
            builder.add(lineno, line, problem)
        spans.append(builder.end())
    store = builder.finish()
    return [attrs.evolve(s, problems=CompiledProblems(store, *span)) for (s, _), span in zip(sequences, spans, strict=True)]


# -- compiled files ----------------------------------------------------------------------

#: a store's packed texts in a file, by name (tails and templates: ``tails/V``, ``templates/V``)
_PACKED = ("lines", "answers", "heard")
_ARRAYS = {"first_line": "q", "num": "d", "mode": "h", "role": "h"}


def _packed_buffers(name: str, t: PackedTexts) -> dict:
    ends = array.array("q", itertools.accumulate(len(b) for b in t.blocks))
    return {
        f"{name}.blocks": b"".join(t.blocks),
        f"{name}.block_ends": ends.tobytes(),
        f"{name}.offsets": array.array("q", t.offsets).tobytes(),
        f"{name}.given": bytes(t.given),
    }


def write_compiled(path: Path, sequences: list[Sequence]) -> None:
    """Write sequences compiled into one store (:func:`compile_sequences`; all of its
    sequences in order, or some of them: then a store of their own) as a compiled file: a
    JSON line (what it is, the source, the sequences' headers, each buffer's place, size
    and CRC-32), then the buffers. Whole or not at all."""
    stores = {id(s.problems.store): s.problems.store for s in sequences}
    if len(stores) != 1:
        raise ValueError("a compiled file holds the sequences of one store")
    (store,) = stores.values()
    spans = [s.problems.span for s in sequences]
    if [lo for lo, _n in spans] != list(itertools.accumulate((n for _lo, n in spans[:-1]), initial=0)) or sum(
        n for _lo, n in spans
    ) != len(store):
        sequences = _restored(sequences)  # some of a store's sequences: made a store of their own
        store = sequences[0].problems.store if sequences else store
    buffers: dict[str, bytes] = {}
    for name in _PACKED:
        buffers.update(_packed_buffers(name, getattr(store, name)))
    for kind in ("tails", "templates"):
        packed = getattr(store, kind)
        for v, t in packed.items():
            owner = min(u for u, o in packed.items() if o is t)  # versions sharing buffers
            if owner == v:
                buffers.update(_packed_buffers(f"{kind}/{v}", t))
    for name, code in _ARRAYS.items():
        buffers[name] = array.array(code, getattr(store, name)).tobytes()
    buffers["flags"] = bytes(store.flags)
    extras: list = []  # headers' extras once each (a game's setup: kilobytes a trial)
    seen: dict[bytes, int] = {}
    heads = []
    for s in sequences:
        obj = header_to_json(s.header, len(s.problems))
        extra = obj.pop("extra", None)
        key = orjson.dumps(extra, option=orjson.OPT_SORT_KEYS)
        if key not in seen:
            seen[key] = len(extras)
            extras.append(extra)
        heads.append([obj, seen[key], *s.problems.span])
    places, offset = {}, 0
    for name, data in buffers.items():
        places[name] = [offset, len(data), zlib.crc32(data)]
        offset += len(data)
    share = {
        kind: {str(v): min(u for u, o in getattr(store, kind).items() if o is t) for v, t in getattr(store, kind).items()}
        for kind in ("tails", "templates")
    }
    head = {
        "kind": "compiled",
        "format": COMPILED_FORMAT,
        "format_version": COMPILED_VERSION,
        "source": store.path,
        "problems": len(store),
        "modes": list(store.modes),
        "versions": share,
        "extras": extras,
        "sequences": heads,
        "buffers": places,
    }
    with atomic_output(Path(path), "wb") as fh:
        fh.write(orjson.dumps(head) + b"\n")
        for data in buffers.values():
            fh.write(data)


def _restored(sequences: list[Sequence]) -> list[Sequence]:
    """Sequences of one store (some of them, in any order) as the sequences of a store of
    their own, holding their problems only, in their order: texts unpacked and packed
    again, numbers copied."""
    store = sequences[0].problems.store
    order = [j for s in sequences for j in range(s.problems.span[0], s.problems.span[0] + s.problems.span[1])]

    def packed(t: PackedTexts) -> PackedTexts:
        reader = t.reader()
        return PackedTexts.of([reader[j] for j in order])

    def take(a, width: int, code: str):
        out = array.array(code)
        for j in order:
            out.extend(a[width * j : width * j + width])
        return out

    def versions(kind: str) -> dict:
        by = getattr(store, kind)
        made: dict = {}
        return {v: made.setdefault(id(t), packed(t)) for v, t in by.items()}

    w, f = len(NUMBERS), len(FLAGS)
    flags = bytes(store.flags)
    own = CompiledStore(
        store.path, take(store.first_line, 1, "q"), packed(store.lines), take(store.num, w, "d"),
        b"".join(flags[f * j : f * j + f] for j in order), store.modes, take(store.mode, 1, "h"),
        take(store.role, 1, "h"), packed(store.answers), packed(store.heard), versions("tails"),
        versions("templates"),
    )  # fmt: skip
    out, lo = [], 0
    for s in sequences:
        n = s.problems.span[1]
        out.append(attrs.evolve(s, problems=CompiledProblems(own, lo, n)))
        lo += n
    return out


class _Reading:
    """A compiled file being read: what is wrong, said as a SequenceFileError naming it."""

    def __init__(self, path: str) -> None:
        self.path = path

    def fail(self, field: str, message: str):
        raise SequenceFileError(self.path, 1, field, message)


def _array(r: _Reading, name: str, data, code: str, n: int):
    size = array.array(code).itemsize
    if len(data) != n * size:
        r.fail(f"buffers.{name}", f"expected {n} values ({n * size} bytes), got {len(data)} bytes")
    return memoryview(data).cast(code)


def _read_packed(r: _Reading, name: str, bufs: dict, n: int) -> PackedTexts:
    """A store's packed texts from its buffers, every block unpacked once and checked
    against its texts' offsets (a block that does not unpack fails here, not in a cycle)."""
    blocks_data = bufs.get(f"{name}.blocks")
    if blocks_data is None:
        r.fail("buffers", f"no {name}")
    n_blocks = -(-n // PackedTexts.BLOCK)
    ends = _array(r, f"{name}.block_ends", bufs.get(f"{name}.block_ends", b""), "q", n_blocks)
    offsets = _array(r, f"{name}.offsets", bufs.get(f"{name}.offsets", b""), "q", n + 1)
    given = bufs.get(f"{name}.given", b"")
    if len(given) != n or any(g not in (0, 1) for g in bytes(given)):
        r.fail(f"buffers.{name}.given", f"expected {n} flags of 0 or 1")
    if n and (offsets[0] != 0 or any(offsets[i] > offsets[i + 1] for i in range(n))):
        r.fail(f"buffers.{name}.offsets", "not a rising run of offsets from 0")
    blocks, start = [], 0
    view = memoryview(blocks_data)
    for b in range(n_blocks):
        end = ends[b]
        if not start <= end <= len(view):
            r.fail(f"buffers.{name}.block_ends", f"block {b} ends outside its buffer")
        block = view[start:end]
        lo, hi = b * PackedTexts.BLOCK, min(n, (b + 1) * PackedTexts.BLOCK)
        try:
            text = zlib.decompress(block)
            text.decode("utf-8")
        except (zlib.error, UnicodeDecodeError) as exc:
            r.fail(f"buffers.{name}.blocks", f"block {b} does not unpack: {exc}")
        if len(text) != offsets[hi] - offsets[lo]:
            r.fail(f"buffers.{name}.blocks", f"block {b} unpacks to {len(text)} bytes, its texts take {offsets[hi] - offsets[lo]}")
        blocks.append(block)
        start = end
    return PackedTexts(tuple(blocks), offsets, bytes(given))


def read_compiled(path: Path | str) -> list[Sequence]:
    """A compiled file's sequences (:func:`write_compiled`), each holding
    :class:`CompiledProblems` of the file's one store. Everything is checked as it is read:
    the first line, every header (as a sequence file's), each buffer's place, size and
    CRC-32, every block (unpacked once), every play mode, role and index; what is wrong is
    one :class:`~sequences.cases.textfiles.SequenceFileError` naming the file and the field."""
    path = str(path)
    r = _Reading(path)
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise SequenceFileError(path, 0, "file", f"cannot read: {describe_error(exc)}") from None
    nl = data.find(b"\n")
    if nl < 0:
        r.fail("line", "no first line: not a compiled file")
    try:
        head = orjson.loads(data[:nl])
    except orjson.JSONDecodeError:
        r.fail("line", "the first line is not JSON: not a compiled file")
    if not isinstance(head, dict) or head.get("format") != COMPILED_FORMAT:
        r.fail("format", f"expected {COMPILED_FORMAT}")
    if head.get("format_version") != COMPILED_VERSION:
        r.fail("format_version", f"this reader knows version {COMPILED_VERSION}")
    n = head.get("problems")
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        r.fail("problems", "expected a count")
    body = memoryview(data)[nl + 1 :]
    bufs = {}
    places = head.get("buffers")
    if not isinstance(places, dict):
        r.fail("buffers", "expected the buffers' places")
    for name, place in places.items():
        if not (isinstance(place, list) and len(place) == 3 and all(isinstance(x, int) and x >= 0 for x in place)):
            r.fail(f"buffers.{name}", "expected [offset, length, crc32]")
        offset, length, crc = place
        if offset + length > len(body):
            r.fail(f"buffers.{name}", f"past the end of the file ({offset + length} > {len(body)} bytes)")
        chunk = body[offset : offset + length]
        if zlib.crc32(chunk) != crc:
            r.fail(f"buffers.{name}", "its CRC-32 does not match: the file is damaged")
        bufs[name] = chunk
    modes = head.get("modes")
    if not isinstance(modes, list) or not all(m in PLAY_MODES or m in ROLES for m in modes):
        r.fail("modes", "expected play modes and roles")
    arrays = {name: _array(r, name, bufs.get(name, b""), code, n * (len(NUMBERS) if name == "num" else 1))
              for name, code in _ARRAYS.items()}  # fmt: skip
    for name in ("mode", "role"):
        if any(not 0 <= i < len(modes) for i in arrays[name]):
            r.fail(f"buffers.{name}", "an index past the play modes and roles")
    for i in arrays["role"]:
        if modes[i] not in ROLES:
            r.fail("buffers.role", f"{modes[i]!r} is not a role")
    flags = bytes(bufs.get("flags", b""))
    if len(flags) != n * len(FLAGS) or any(f > KICK_UNKNOWN for f in flags):
        r.fail("buffers.flags", f"expected {len(FLAGS)} flags a problem")
    packed = {name: _read_packed(r, name, bufs, n) for name in _PACKED}
    by_kind = {}
    versions = head.get("versions")
    if not isinstance(versions, dict):
        r.fail("versions", "expected the versions compiled")
    for kind in ("tails", "templates"):
        share = versions.get(kind)
        if not isinstance(share, dict) or not share:
            r.fail(f"versions.{kind}", "expected the versions compiled")
        owners = {}
        out = {}
        for v, owner in share.items():
            if not (v.isdigit() and 1 <= int(v) <= 19 and isinstance(owner, int) and 1 <= owner <= 19):
                r.fail(f"versions.{kind}", f"not a protocol version: {v}")
            if owner not in owners:
                owners[owner] = _read_packed(r, f"{kind}/{owner}", bufs, n)
            out[int(v)] = owners[owner]
        by_kind[kind] = out
    store = CompiledStore(
        path, arrays["first_line"], packed["lines"], arrays["num"], flags, tuple(modes),
        arrays["mode"], arrays["role"], packed["answers"], packed["heard"], by_kind["tails"],
        by_kind["templates"],
    )  # fmt: skip
    extras = head.get("extras")
    heads = head.get("sequences")
    if not isinstance(extras, list) or not isinstance(heads, list):
        r.fail("sequences", "expected the sequences' headers")
    out, covered = [], 0
    for k, item in enumerate(heads):
        if not (isinstance(item, list) and len(item) == 4 and isinstance(item[0], dict)):
            r.fail(f"sequences[{k}]", "expected [header, extra, first, problems]")
        obj, extra, lo, count = item
        if not (isinstance(extra, int) and 0 <= extra < len(extras)) or extras[extra] is not None and not isinstance(extras[extra], dict):
            r.fail(f"sequences[{k}]", "its extra is not one of the file's")
        if not (isinstance(lo, int) and isinstance(count, int) and lo == covered and count >= 0 and lo + count <= n):
            r.fail(f"sequences[{k}]", "its problems are not the next of the store's")
        covered += count
        header_obj = {**obj, **({"extra": extras[extra]} if extras[extra] is not None else {})}
        header, expected = header_from_json(header_obj, Where(path, 1))
        if expected is not None and expected != count:
            r.fail(f"sequences[{k}].problems", f"says {expected} problems, the store has {count}")
        out.append(Sequence(header, CompiledProblems(store, lo, count)))
    if covered != n:
        r.fail("sequences", f"they hold {covered} problems, the store {n}")
    return out


# -- compiling a large file in parts (the daemon's workers, one part each) ---------------


@attrs.frozen
class PartPlan:
    """One part of a sequence file to compile: its bytes (``start``, ``end``), its first
    line's number, the sequence it begins inside (None: it begins at a header), and the
    line after it where that goes on with the same sequence (a kick's outcome is read from
    the next problem)."""

    start: int
    end: int
    first_line: int
    continues: object | None = None  # sequences.cases.seqfile.Continued
    lookahead: str | None = None


def plan_parts(data: bytes, path: str, parts: int) -> tuple[list[PartPlan], set[int]]:
    """Where to cut a sequence file's bytes into about ``parts`` parts of whole blocks of
    problems (each but the last a multiple of :attr:`PackedTexts.BLOCK` problems, so that
    their buffers join as they are), and the observed players' versions its header lines
    name. A part begins at a problem line (inside a sequence: its header goes with it) or at
    a header line. Lines that are not JSON are left to the parts' readers to name."""
    starts = [0]
    lines = data.split(b"\n")
    offset = 0
    headers: list = []  # (line index, header, its count, line number) of each header line
    problem_at: list[int] = []  # the line index of each problem, in order
    versions: set[int] = set()
    for i, raw in enumerate(lines):
        starts.append(offset + len(raw) + 1)
        offset += len(raw) + 1
        text = raw.strip()
        if not text:
            continue
        if is_header_line(text.decode("utf-8", "replace")):
            try:
                obj = orjson.loads(text)
                header, expected = header_from_json(obj, Where(path, i + 1))
            except (orjson.JSONDecodeError, SequenceFileError):
                return [PartPlan(0, len(data), 1)], versions  # the reader says what is wrong
            headers.append((i, header, expected, i + 1))
            if header.version is not None:
                versions.add(header.version)
        else:
            problem_at.append(i)
    n = len(problem_at)
    per = max(PackedTexts.BLOCK, -(-n // max(1, parts) // PackedTexts.BLOCK) * PackedTexts.BLOCK)
    cuts = list(range(per, n, per))
    if not cuts or not headers or headers[0][0] > (problem_at[0] if problem_at else 0):
        return [PartPlan(0, len(data), 1)], versions
    plans, begin_line, begin_cont = [], 0, None
    h = 0  # the header of the problem at the cut
    for cut in cuts:
        line = problem_at[cut]
        while h + 1 < len(headers) and headers[h + 1][0] < line:
            h += 1
        hline, header, expected, hno = headers[h]
        first_of_sequence = problem_at[cut - 1] < hline
        if first_of_sequence:
            end_line, cont = hline, None  # the part begins at its header line
        else:
            before = sum(1 for k in range(cut - 1, -1, -1) if problem_at[k] > hline)
            end_line, cont = line, Continued(header, before, expected, hno)
        look = None if cont is None else lines[line].decode("utf-8", "replace")
        plans.append(PartPlan(starts[begin_line], starts[end_line], begin_line + 1, begin_cont, look))
        begin_line, begin_cont = end_line, cont
    plans.append(PartPlan(starts[begin_line], len(data), begin_line + 1, begin_cont))
    return plans, versions


@attrs.frozen
class CompiledPart:
    """One part compiled: its store and its sequences as (header, first problem in the
    store, problems), the first one going on from the part before where the plan says so."""

    store: CompiledStore
    sequences: tuple


def compile_part(text: str, path: str, versions, plan: PartPlan) -> CompiledPart:
    """A part of a sequence file (:func:`plan_parts`) read, checked and compiled for
    ``versions`` (all the file's: every part compiles the same)."""
    builder = StoreBuilder(path, versions)

    read = read_sequence_text(text, path, compact=True, compiler=_compiler_of(builder), first_line=plan.first_line,
                              continues=plan.continues, goes_on=plan.lookahead is not None)  # fmt: skip
    if plan.lookahead is not None:
        lineno = plan.first_line + text.count("\n")
        step = (plan.continues.before if plan.continues is not None and len(read) == 1 else 0) + read[-1].problems[1]
        builder.look_ahead(problem_from_line(plan.lookahead, path, lineno, step))
    return CompiledPart(builder.finish(), tuple((s.header, *s.problems) for s in read))


def join_parts(parts: list[CompiledPart], plans: list[PartPlan], path: str) -> list[Sequence]:
    """The parts of one file joined into one store and its sequences; the count each header
    line says checked for a sequence that went on from part to part."""
    store = _join_stores([p.store for p in parts], path)
    out: list[list] = []  # [header, lo, n, what its header line says of its count]
    base = 0
    for part, plan in zip(parts, plans, strict=True):
        for k, (header, lo, n) in enumerate(part.sequences):
            if k == 0 and plan.continues is not None:
                out[-1][2] += n  # the sequence the part before ended in goes on
                out[-1][3] = plan.continues
            else:
                out.append([header, base + lo, n, None])
        base += len(part.store)
    for _header, _lo, n, c in out:
        if c is not None and c.expected is not None and n != c.expected:
            raise SequenceFileError(path, c.header_line, "header.problems", f"says {c.expected} problems, the file has {n}")
    return [Sequence(h, CompiledProblems(store, lo, n)) for h, lo, n, _c in out]


def _join_packed(texts: list[PackedTexts]) -> PackedTexts:
    blocks: tuple = ()
    offsets = array.array("q", [0])
    given = b""
    shift = 0
    for t in texts:
        blocks += tuple(t.blocks)
        offsets.extend(o + shift for o in list(t.offsets)[1:])
        shift += t.offsets[len(t)]
        given += bytes(t.given)
    return PackedTexts(blocks, offsets, given)


def _join_stores(stores: list[CompiledStore], path: str) -> CompiledStore:
    if len(stores) == 1:
        return stores[0]
    for s in stores[:-1]:
        assert len(s) % PackedTexts.BLOCK == 0, "parts are cut at whole blocks"
    modes = tuple(dict.fromkeys(m for s in stores for m in s.modes))
    index = {m: i for i, m in enumerate(modes)}

    def indexes(name: str):
        out = array.array("h")
        for s in stores:
            out.extend(index[s.modes[i]] for i in getattr(s, name))
        return out

    def cat(name: str, code: str):
        out = array.array(code)
        for s in stores:
            out.extend(getattr(s, name))
        return out

    def by_version(kind: str) -> dict:
        first = getattr(stores[0], kind)
        joined: dict = {}
        out = {}
        for v, t in first.items():
            owner = min(u for u, o in first.items() if o is t)
            if owner not in joined:
                joined[owner] = _join_packed([getattr(s, kind)[owner] for s in stores])
            out[v] = joined[owner]
        return out

    return CompiledStore(
        path, cat("first_line", "q"), _join_packed([s.lines for s in stores]), cat("num", "d"),
        b"".join(bytes(s.flags) for s in stores), modes, indexes("mode"), indexes("role"),
        _join_packed([s.answers for s in stores]), _join_packed([s.heard for s in stores]),
        by_version("tails"), by_version("templates"),
    )  # fmt: skip
