"""Problems compiled for the wire: what a client is sent for each problem of a sequence,
made once, ahead of its cycle, off the event loop (:mod:`fakeserver.daemon.compiling` runs
:func:`compile_text` in a worker process while a sequence is fed).

For each protocol version asked, a problem's see text after the time (``(see T`` is the
slot the loop fills) and its sense_body template (the counters are the slots); for every
problem its checked JSON line (what the case log keeps of it) and the facts the loop needs
to present it (:class:`Facts`: time, play mode, role, the clock standing still, whether it
has a see, its recorded offsets, the ball's distance, whether a recorded kick ran, its
hears) and its known answer. The texts are made by the codec itself (:func:`~.feeding.see_tail`,
:meth:`SenseBodyTemplate.of`): compiling changes when they are made, never what they are.

Everything is held in a few large buffers (:class:`PackedTexts`, plain arrays of numbers): 150,000 problems
are a handful of Python objects, which cross a process boundary as fast as memory copies,
and which the garbage collector never walks. A version not compiled, or a low-quality see,
is made from the decoded problem on first use, as for a feed held as lines.
"""

from __future__ import annotations

import array
import itertools
import json
import zlib

import attrs
import orjson

from sequences.problem import Action, Problem, Sequence
from sequences.scene import Heard
from sequences.scene_json import _NON_FINITE, action_to_json, heard_to_json
from sequences.seqfile import CompactProblems, read_sequence_text

from ..bridge.render import see_text_class, sense_body_event
from ..protocol import SenseBodyTemplate
from ..protocol.sense_body import template_class

__all__ = ["Facts", "PackedTexts", "CompiledProblems", "ProblemCompiler", "compile_text", "facts_of"]

_NAN = float("nan")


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
        problem.time,
        problem.play_mode,
        problem.role,
        problem.clock_stopped,
        problem.scene.objects is not None,
        problem.see_offset_ms,
        problem.cycle_ms,
        problem.since_init_ms,
        problem.answer_offset_ms,
        _ball_dist(problem),
        _kick_ran(problem, following),
        problem.scene.heard,
    )


class PackedTexts:
    """Texts (or None) read in order, held zlib-compressed in blocks of :attr:`BLOCK` (the
    last block read kept unpacked): a feed's lines, see texts, templates and answers, which
    the loop reads once a problem, in order (a recorded problem's JSON line is 1.6 KB, about
    0.3 packed; unpacking a block costs under a microsecond a problem)."""

    __slots__ = ("blocks", "offsets", "given", "_block", "_data")

    BLOCK = 64

    def __init__(self, blocks: tuple, offsets: array.array, given: bytes) -> None:
        self.blocks = blocks
        self.offsets = offsets  # "q", n + 1: each text's start in the unpacked stream
        self.given = given  # 1 where text i is given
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
        return blocks + len(self.offsets) * self.offsets.itemsize + len(self.given)


#: a sense_body template's parts in one text (none of them holds this character)
_SEP = "\x1f"


def _template_text(t: SenseBodyTemplate) -> str:
    return _SEP.join((t.body, t.arm, str(t.tackle_expires), t.tail))


def _template_of(text: str, version: int) -> SenseBodyTemplate:
    body, arm, expires, tail = text.split(_SEP)
    return SenseBodyTemplate(version, body, arm, int(expires), tail)


class CompiledProblems(CompactProblems):
    """A sequence's problems compiled (:class:`ProblemCompiler`): as a sequence, the decoded
    problems (from their lines, the last few kept); :meth:`facts`, :meth:`answer`,
    :meth:`tail`, :meth:`template` and :meth:`line` without decoding anything."""

    __slots__ = (  # and CompactProblems': _lines (here PackedTexts), _path, _first_line, _recent
        "_num",
        "_flags",
        "_modes",
        "_mode",
        "_role",
        "_answers",
        "_heard",
        "_tails",
        "_templates",
        "_recent_facts",
    )

    #: the numbers of a problem, in each row of ``_num``
    _NUM = ("time", "see_offset_ms", "cycle_ms", "since_init_ms", "answer_offset_ms", "ball_dist")

    def __init__(self, path, first_line, lines, num, flags, modes, mode, role, answers, heard, tails, templates):
        self._path = path
        self._first_line = first_line  # array "q": the file line of each problem, for messages
        self._lines = lines  # PackedTexts: the checked JSON lines
        self._num = num  # array "d", 6 a problem: _NUM, NaN where not given
        self._flags = flags  # bytes, 3 a problem: clock_stopped, has_see, kick_ran (2: None)
        self._modes = modes  # tuple of names: play modes and roles
        self._mode = mode  # array "h": index into _modes
        self._role = role  # array "h": index into _modes
        self._answers = answers  # PackedTexts: the known answer's JSON, where given
        self._heard = heard  # PackedTexts: the hears' JSON list, where any
        self._tails = tails  # version -> PackedTexts (normal quality)
        self._templates = templates  # version -> PackedTexts
        self._recent: dict[int, Problem] = {}
        self._recent_facts: dict[int, Facts] = {}

    @property
    def versions(self) -> frozenset[int]:
        return frozenset(self._tails)

    def raw_line(self, i: int) -> bytes:
        return self._lines.raw(i)

    def facts(self, i: int) -> Facts:
        f = self._recent_facts.get(i)
        if f is not None:
            return f
        time, see_off, cycle_ms, since, ans_off, ball = self._num[6 * i : 6 * i + 6]
        flags = self._flags
        kick = flags[3 * i + 2]
        heard = ()
        raw = self._heard.raw(i)
        if raw is not None:  # written by the compiler from checked values: no checks again
            heard = tuple(Heard(**h) for h in orjson.loads(raw))
        modes = self._modes
        f = Facts(
            int(time),
            modes[self._mode[i]],
            modes[self._role[i]],
            flags[3 * i] == 1,
            flags[3 * i + 1] == 1,
            None if see_off != see_off else see_off,  # NaN: not given
            None if cycle_ms != cycle_ms else cycle_ms,
            None if since != since else since,
            None if ans_off != ans_off else ans_off,
            None if ball != ball else ball,
            None if kick == 2 else kick == 1,
            heard,
        )
        if len(self._recent_facts) >= self._KEEP:
            del self._recent_facts[next(iter(self._recent_facts))]
        self._recent_facts[i] = f
        return f

    def answer(self, i: int) -> Action | None:
        """The known answer of problem ``i`` (the observed player's action), or None."""
        raw = self._answers.raw(i)
        if raw is None:
            return None
        a = orjson.loads(raw)
        return Action(
            a["name"],
            tuple(_NON_FINITE[x] if type(x) is str else float(x) for x in a["args"]),
            tuple((n, tuple(xs)) for n, xs in a.get("others", ())),
        )

    def answer_json(self, i: int) -> str | None:
        """The known answer's JSON text as compiled (``action_line``'s text), or None."""
        raw = self._answers.raw(i)
        return None if raw is None else raw.decode("utf-8")

    def tail(self, i: int, version: int) -> str | None:
        """The see text after the time for ``version`` (None: no see); KeyError where the
        version was not compiled."""
        return self._tails[version][i]

    def template(self, i: int, version: int) -> SenseBodyTemplate:
        """The sense_body template for ``version``; KeyError where it was not compiled."""
        return _template_of(self._templates[version][i], version)

    @property
    def nbytes(self) -> int:
        """The bytes its buffers hold."""
        texts = [self._lines, self._answers, self._heard, *self._tails.values(), *self._templates.values()]
        texts = list({id(t.blocks): t for t in texts}.values())  # buffers shared by versions once
        arrays = (self._first_line, self._num, self._mode, self._role)
        return (
            sum(t.nbytes for t in texts)
            + sum(len(a) * a.itemsize for a in arrays)
            + len(self._flags)
        )


class ProblemCompiler:
    """Compiles one sequence's problems as they are read (each with its checked line), for
    the protocol versions asked; :meth:`finish` gives the :class:`CompiledProblems`."""

    def __init__(self, path: str, versions) -> None:
        self.path = path
        self.versions = sorted(set(versions))
        self._lines: list[str] = []
        self._first_line: list[int] = []
        self._num: list[tuple] = []
        self._flags: list[tuple] = []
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

    def add(self, lineno: int, line: str, problem: Problem) -> None:
        from .feeding import see_tail

        if self._last is not None:
            self._set_kick(self._last, problem)
        self._last = problem
        f = facts_of(problem, None)
        self._lines.append(line)
        self._first_line.append(lineno)
        self._num.append(
            tuple(
                _NAN if x is None else x
                for x in (
                    f.time,
                    f.see_offset_ms,
                    f.cycle_ms,
                    f.since_init_ms,
                    f.answer_offset_ms,
                    f.ball_dist,
                )
            )
        )
        self._flags.append((f.clock_stopped, f.has_see, 2))
        self._mode.append(f.play_mode)
        self._role.append(f.role)
        compact = {"separators": (",", ":")}
        answer = problem.answer
        self._answers.append(None if answer is None else json.dumps(action_to_json(answer), **compact))
        heard = [heard_to_json(h) for h in f.heard]
        self._heard.append(json.dumps(heard, **compact) if heard else None)
        objects = problem.scene.objects
        body = sense_body_event(0, problem.scene.body)
        for k, v in self._see_version.items():
            self._tails[k].append(None if objects is None else see_tail(objects, v))
        for k, v in self._body_version.items():
            self._templates[k].append(_template_text(SenseBodyTemplate.of(body, v)))

    def _set_kick(self, p: Problem, q: Problem) -> None:
        ran = _kick_ran(p, q)
        if ran is not None:
            stopped, has_see, _ = self._flags[-1]
            self._flags[-1] = (stopped, has_see, int(ran))

    def finish(self) -> CompiledProblems:
        names = tuple(dict.fromkeys([*self._mode, *self._role]))
        index = {n: i for i, n in enumerate(names)}
        return CompiledProblems(
            self.path,
            array.array("q", self._first_line),
            PackedTexts.of(self._lines),
            array.array("d", itertools.chain.from_iterable(self._num)),
            bytes(itertools.chain.from_iterable(self._flags)),
            names,
            array.array("h", [index[m] for m in self._mode]),
            array.array("h", [index[r] for r in self._role]),
            PackedTexts.of(self._answers),
            PackedTexts.of(self._heard),
            _by_version(self._see_of, self._tails),
            _by_version(self._body_of, self._templates),
        )


def _by_version(class_of: dict, texts: dict) -> dict:
    """Each version's packed texts: one set of buffers a class, a reader each (each keeps
    its own unpacked block)."""
    packed = {k: PackedTexts.of(t) for k, t in texts.items()}
    return {v: PackedTexts(*packed[k].__getstate__()) for v, k in class_of.items()}


def compile_text(text: str, path: str, versions) -> list[Sequence]:
    """A sequence file's text read, checked and compiled for ``versions`` and each
    sequence's observed player's version: its sequences, each holding
    :class:`CompiledProblems`. Bad input raises :class:`~sequences.textfiles.SequenceFileError`
    naming the file, line and field, as :func:`~sequences.seqfile.read_sequence_text` does."""
    versions = set(versions)

    def compiler(header) -> ProblemCompiler:
        extra = {header.version} if header.version is not None else set()
        return ProblemCompiler(path, versions | extra or {19})

    return read_sequence_text(text, path, compact=True, compiler=compiler)
