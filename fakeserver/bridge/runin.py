"""Run-in connecting problems (``--method runin``): the problem of interest's own world
rewound by the game's physics and, where the cycles between are known, the start's run on
and blended into it (:mod:`sequences.connecting.runin`), every step seen by rcssserver's rules
(:func:`fakeserver.bridge.world.render_step`)."""

from __future__ import annotations

import attrs

from sequences.cases.problem import Problem
from sequences.connecting.closed import script_of
from sequences.connecting.runin import Physics, advance, as_world, rewind, with_unseen
from sequences.connecting.world import Limits, walk, world_of

from .world import guess_synch_see, render_step

__all__ = ["RUN_IN", "connect_runin"]

#: the run-in's length: helios-base's depth curve (issue #27) rises to a global F of 0.90 at 4
#: cycles of real context before the target (0.52 at none, 0.95 at 32)
RUN_IN = 4


def connect_runin(
    start: Problem,
    end: Problem,
    alpha: float = 0.05,
    *,
    version: int = 19,
    limits: Limits | None = None,
    physics: Physics | None = None,
    n: int = RUN_IN,
    synch_see: bool | None = None,
    cycles: int | None = None,
    closed: bool = False,
) -> list[Problem] | None:
    """The connecting problems from ``start`` to ``end`` (role ``connecting``, without the end
    itself), by what is known of the two:

    * the world walk to the end's world ``n`` cycles back, then the run-in
      (:func:`sequences.connecting.runin.rewind`); only the run-in where the start cannot be localised;
    * ``cycles``, how many cycles really passed from the start to the end, where that is
      known (both of one episode: the connecting design, ``sequence --cut``): the bridge
      takes ``cycles - 1`` steps, the run-in at most that many, the walk the rest;
    * the cycles known and the end without a see (no world of its own: what the expert
      has at it is what it saw before): the start's world run on through them by the
      game's physics (:func:`sequences.connecting.runin.advance`).

    ``closed``: the run-in's steps are closed-loop (each carries its world,
    :func:`sequences.connecting.closed.script_of`; the daemon shows it from the observer the
    expert's own commands moved, :mod:`sequences.connecting.closed`), their worlds with the
    start's objects the end does not see, moved on (:func:`sequences.connecting.runin.with_unseen`:
    the expert is shown them where it looks); the walk before them is shown as made.

    None where the end has a see that cannot be localised (Algorithm 1 bridges it); none
    where the end has no see and the cycles are not known."""
    if cycles is not None:
        if cycles < 1:
            raise ValueError(f"the end comes 1 or more cycles after the start, not {cycles}")
        n = min(n, cycles - 1)
    if end.scene.objects is None and cycles is None:
        return []  # no world at the end, and no cycles to run the start's on through
    a = world_of(start.scene) if start.scene.objects is not None else None
    b = world_of(end.scene) if end.scene.objects is not None else None
    if end.scene.objects is not None and b is None:
        return None
    if synch_see is None:
        synch_see = guess_synch_see(*(p.scene for p, w in ((start, a), (end, b)) if w is not None))
    if b is None:  # no see at the end: the start's world runs on through the cycles known
        steps = [] if a is None else advance(a, cycles - 1, physics)
        looped = len(steps) if closed else 0
    else:
        run = rewind(b, n, physics)
        # with the cycles known, the walk takes those the run-in leaves (K = 1: no step)
        k = None if cycles is None else cycles - n
        steps = [] if a is None else walk(a, as_world(run[0]) if run else b, limits or Limits(alpha=alpha), k)
        if closed and a is not None:
            # a closed loop shows what the expert looks at: the start's objects the end
            # does not see are there too, moved on
            run = with_unseen(run, a, b, len(steps) + 1, physics)
        steps += run
        looped = len(run) if closed else 0
    # as Algorithm 1's and the world walk's: the end's time and play mode
    out = [Problem(render_step(st, version, synch_see), end.time, end.play_mode, "connecting") for st in steps]
    for i in range(len(out) - looped, len(out)):
        out[i] = attrs.evolve(out[i], world=script_of(steps[i]))
    return out
