"""Problems, actions and sequences: what the fake server presents and what it expects back.

A *problem* is one cycle of stimuli: the scene (see, sense_body, hear), the play mode, and
when it was originally perceived; with its role in the sequence (``context`` warm-up,
``connecting`` step, ``target`` problem of interest) and, where known, the known answer.
A *sequence* is an ordered list of problems with a header saying how it was made and for which
observed player.
"""

from __future__ import annotations

import attrs

from .scene import Scene, SeenObject

__all__ = [
    "Action",
    "Problem",
    "WorldScript",
    "SequenceHeader",
    "Sequence",
    "ROLES",
    "BODY_ACTIONS",
    "ACTION_ARITY",
]

ROLES = ("context", "connecting", "target")
#: the body actions of the paper's cases, and "none" for a cycle without one
BODY_ACTIONS = ("dash", "turn", "kick", "catch", "move", "tackle", "none")
#: how many arguments each action takes (``fakeserver.bridge.actions`` says which are which)
ACTION_ARITY = {
    "dash": (1, 2, 4),
    "turn": (1,),
    "kick": (2,),
    "catch": (1,),
    "move": (2,),
    "tackle": (1, 2),
    "none": (0,),
}


@attrs.frozen
class Action:
    """The body command of a cycle (``none`` when the agent sent none) with its arguments,
    and the other commands sent with it (``turn_neck``, ``change_view``, ``say``...) as
    (name, args) pairs."""

    name: str = "none"
    args: tuple[float, ...] = ()
    others: tuple[tuple[str, tuple], ...] = ()

    def __attrs_post_init__(self) -> None:
        if self.name not in BODY_ACTIONS:
            raise ValueError(f"unknown body action {self.name!r}")
        if len(self.args) not in ACTION_ARITY[self.name]:
            raise ValueError(f"{self.name} takes {ACTION_ARITY[self.name]} arguments, not {self.args}")


@attrs.frozen
class WorldScript:
    """The world a closed-loop connecting step is made of, in field coordinates
    (rcssserver's: y down, angles clockwise): where the step's plan puts the observer
    (``pose``: x, y, head direction on the field, neck angle; ``v``: its velocity) and the
    ball and players (``objects``: the seen objects each stands for, their identity;
    ``xy``, ``vel``; ``body``: its body direction on the field, None where not seen). The
    daemon shows the step from where the expert's own commands moved the observer since
    the loop began, not from ``pose`` (``docs/connectors.md``, closed-loop steps)."""

    pose: tuple[float, float, float, float]
    v: tuple[float, float] = (0.0, 0.0)
    objects: tuple[SeenObject, ...] = ()
    xy: tuple[tuple[float, float], ...] = ()
    vel: tuple[tuple[float, float], ...] = ()
    body: tuple[float | None, ...] = ()

    def __attrs_post_init__(self) -> None:
        n = len(self.objects)
        if not len(self.xy) == len(self.vel) == len(self.body) == n:
            raise ValueError(f"a world script's {n} objects need as many positions, velocities and bodies")


@attrs.frozen
class Problem:
    """One cycle to present.

    ``see_offset_ms`` is when in the cycle the see came (0 for synch-see; for classic see it
    varies with the view mode and matters to agents that time their commands); None lets the
    daemon follow the agent's own view schedule.

    ``clock_stopped``: the recorded game clock stood still at this problem (after a goal, an
    offside, a foul, before a kick-off rcssserver keeps sending the same time), so the wire
    time does not advance for it.

    ``cycle_ms``: how long the recorded cycle lasted (rcssserver's real cycles run about 1%
    long, so an agent's own timer drifts against them); with recorded timing the daemon's
    cycle lasts as long. ``since_init_ms``: when its sense_body came after the observed
    player's init reply: the phase of the recorded cycles against the agent's own timer,
    which starts when it gets its init reply. ``answer_offset_ms``: when the observed
    player's first body command of the cycle came after its sense_body: what the daemon
    locks its cycle phase to, for an agent that acts on its own timer."""

    scene: Scene
    time: int = 0  # the original cycle; never sent on the wire
    play_mode: str = "play_on"
    role: str = "target"
    see_offset_ms: float | None = None
    answer: Action | None = None
    clock_stopped: bool = False
    cycle_ms: float | None = None
    since_init_ms: float | None = None
    answer_offset_ms: float | None = None
    #: a closed-loop connecting step's world (shown from the observer the expert's commands
    #: moved: :class:`WorldScript`); None for a problem shown as it is
    world: WorldScript | None = None

    def __attrs_post_init__(self) -> None:
        if self.role not in ROLES:
            raise ValueError(f"unknown role {self.role!r}")


@attrs.frozen
class SequenceHeader:
    id: str
    made_by: str = "hand"
    alpha: float | None = None
    source_case: str | None = None
    target: str | None = None
    team: str | None = None  # the observed player, to address the sequence to
    side: str | None = None
    unum: int | None = None
    goalie: bool = False
    version: int | None = None  # protocol version the problems were observed with
    start_play_mode: str | None = None  # play mode at the first problem (default: its own)
    timing: str = "follow"  # follow the agent's commands, or "recorded"
    extra: tuple[tuple[str, object], ...] = ()

    def __attrs_post_init__(self) -> None:
        if self.timing not in ("follow", "recorded"):
            raise ValueError(f"timing must be 'follow' or 'recorded', not {self.timing!r}")


@attrs.frozen
class Sequence:
    header: SequenceHeader
    problems: tuple[Problem, ...] = ()

    @property
    def id(self) -> str:
        return self.header.id

    def __len__(self) -> int:
        return len(self.problems)
