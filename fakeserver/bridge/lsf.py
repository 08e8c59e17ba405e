"""Case bases written as ``.lsf`` traces (the format of ``shared/data/krislet_small_1.lsf``):
one message a line in the order the agent saw or sent them, so that learners and trainers
that read ``.lsf`` can use the cases a campaign acquired.

Per episode: the agent's ``init``, the server's init reply, then per case the referee's
announcement of a new play mode (where the case's own hears do not carry it), the hears
that came before its sense_body, the ``sense_body``, the ``see`` (where the case has one),
the other hears, then the answered command and the other commands the agent sent in the
cycle. ``fakeserver import`` reads it back to the same cases (scenes, actions, times, play
modes, where the clock stood still); what an ``.lsf`` has no place for is not written: the
arrival times of a recorded ``.jsonl`` (see and hear offsets, cycle lengths: an ``.lsf``'s
see offsets are rcssserver's visual-check rule), and the game's setup."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

from sequences.cases.case import CaseBase, Episode
from sequences.cases.storage import atomic_output

from ..protocol import Hear, Init, format_command, format_server_message, play_mode_of
from ..protocol.init_port import format_init
from ..protocol.server_events import InitReply
from .actions import command_of
from .render import hear_event, see_tail, sense_body_event

__all__ = ["episode_lsf_lines", "write_lsf", "lsf_paths"]


def episode_lsf_lines(e: Episode) -> Iterator[str]:
    """The ``.lsf`` lines of one episode (each without its newline)."""
    version = e.version or 19
    cases = e.cases
    mode = cases[0].play_mode if len(cases) else "before_kick_off"
    yield format_init(Init(e.team or "Expert", float(version)))
    yield format_server_message(InitReply(e.side or "l", e.unum or 1, mode), version)
    for c in cases:
        t = c.time
        heard = c.scene.heard
        announced = any(h.sender == "referee" and play_mode_of(h.message) == c.play_mode for h in heard)
        if c.play_mode != mode and not announced:
            yield format_server_message(Hear(t, "referee", c.play_mode), version)
        for h in heard:
            if h.before_sense_body:
                yield format_server_message(hear_event(t, h), version)
        yield format_server_message(sense_body_event(t, c.scene.body), version)
        after = [h for h in heard if not h.before_sense_body]
        # a referee's hear stays in this cycle where a message other than a sense_body
        # follows it (the reader's rule): the see goes after the last of them
        last_referee = max((i for i, h in enumerate(after) if h.sender == "referee"), default=-1)
        for h in after[: last_referee + 1]:
            yield format_server_message(hear_event(t, h), version)
        if c.scene.objects is not None:
            yield f"(see {t}{see_tail(c.scene.objects, version, recorded_flags=True)}"
        for h in after[last_referee + 1 :]:
            yield format_server_message(hear_event(t, h), version)
        mode = c.play_mode
        for h in heard:  # the mode the agent has heard by the cycle's end
            if h.sender == "referee" and play_mode_of(h.message) is not None:
                mode = play_mode_of(h.message)
        cmd = command_of(c.action)
        if cmd is not None:
            yield format_command(cmd)
        for name, args in c.action.others:
            yield f"({name}{''.join(' ' + a for a in args)})"


def lsf_paths(target: Path, cb: CaseBase) -> list[tuple[Path, Episode]]:
    """Where each episode goes: ``target`` itself for a case base of one episode, else
    ``STEM.EPISODE.lsf`` beside it (an ``.lsf`` is one agent's stream)."""
    target = Path(target)
    episodes = list(cb.episodes)
    if len(episodes) == 1:
        return [(target, episodes[0])]
    stem = target.name[: -len(".lsf")]
    return [(target.with_name(f"{stem}.{e.id}.lsf"), e) for e in episodes]


def write_lsf(target: Path, cb: CaseBase) -> list[Path]:
    """Write the case base as ``.lsf`` traces (:func:`lsf_paths`), each whole or not at all;
    the files written."""
    written = []
    for path, e in lsf_paths(target, cb):
        with atomic_output(path) as fh:
            for line in episode_lsf_lines(e):
                fh.write(line + "\n")
        written.append(path)
    return written
