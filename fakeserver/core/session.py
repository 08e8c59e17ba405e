"""One player's session: an explicit state machine with rcssserver's command rules, no I/O.

The daemon feeds it each datagram from the player's dedicated port together with the cycle's
context (time, play mode, whether the ball is kickable in the problem shown), and gets back
what to send now, what to send right after the next sense_body, and what the player did.

States (a table, as h11 keeps its own)::

    CONNECTED --start_sequence--> PLAYING --end_sequence--> IDLE --start_sequence--> PLAYING
        any state --bye / vanished--> GONE          (GONE is final)

Command rules (``Player::*`` in player.cpp; ``PROTOCOL_NOTES.md`` section 5):

* body commands (dash, turn, kick, long_kick, catch, move, tackle) run once per cycle, the
  first one wins (``M_command_done``); turn_neck has its own per-cycle flag;
* counters as rcssserver counts them: kick only when the ball is kickable and the play mode
  allows it, catch only for a goalie in play_on, move only in before_kick_off / after a goal
  (or a goalie after a catch, at most goalie_max_moves times: then ``(error too_many_moves)``
  and the counter still goes up), say only for messages up to say_msg_size characters;
* replies: ``(warning moving_to_opponent_field)``, ``(score T OURS THEIRS)``,
  ``(ok clang (ver A B))``, ``(ok synch_see)`` (and the switch of view timing),
  ``(ok gaussian_see)``, ``(ok compression N)``, and the speaker's own hear: at once for v<8,
  after the next sense_body, labelled with the new cycle, for v8+;
* ``change_view ... low`` is ignored in synch-see mode.
"""

from __future__ import annotations

import enum
from types import MappingProxyType

import attrs

from sequences.cases.field import initial_position

from ..protocol.events import (
    BODY_COMMANDS,
    AttentionTo,
    Bye,
    Catch,
    ChangeFocus,
    ChangeView,
    Clang,
    Compression,
    Dash,
    Done,
    Ear,
    Error,
    GaussianSee,
    Hear,
    Kick,
    LongKick,
    Move,
    Ok,
    PlayerDatagram,
    PointTo,
    Say,
    Score,
    ScoreRequest,
    SenseBodyRequest,
    SynchSee,
    Tackle,
    Turn,
    TurnNeck,
    Warning,
)
from .roster import Slot

__all__ = ["SessionState", "CycleContext", "Handled", "Counters", "PlayerSession", "TRANSITIONS"]


class Ran(enum.Enum):
    """What running a command was, where the cycle needs to know (else None)."""

    BODY = "body"  # the cycle's body command
    SENSE_BODY = "sense_body"  # a sense_body asked for


class SessionState(enum.Enum):
    CONNECTED = "connected"  # init done, no sequence yet
    PLAYING = "playing"  # presenting a sequence
    IDLE = "idle"  # between sequences
    GONE = "gone"  # said bye or vanished: final


TRANSITIONS: dict[tuple[SessionState, str], SessionState] = {
    (SessionState.CONNECTED, "start_sequence"): SessionState.PLAYING,
    (SessionState.IDLE, "start_sequence"): SessionState.PLAYING,
    (SessionState.PLAYING, "end_sequence"): SessionState.IDLE,
    (SessionState.CONNECTED, "gone"): SessionState.GONE,
    (SessionState.PLAYING, "gone"): SessionState.GONE,
    (SessionState.IDLE, "gone"): SessionState.GONE,
}

# play modes in which a kick never counts (Player::kick)
_NO_KICK_MODES = frozenset(
    "before_kick_off goal_l goal_r offside_l offside_r illegal_defense_l illegal_defense_r "
    "foul_charge_l foul_charge_r foul_push_l foul_push_r back_pass_l back_pass_r "
    "free_kick_fault_l free_kick_fault_r catch_fault_l catch_fault_r time_over".split()
)
_MOVE_MODES = frozenset(["before_kick_off", "goal_l", "goal_r"])  # after a goal: goal_l/_r


@attrs.frozen
class CycleContext:
    """What the session needs to know of the cycle a datagram arrives in."""

    time: int
    play_mode: str = "before_kick_off"
    ball_kickable: bool = False
    caught_ball: bool = False  # this goalie caught the ball (free kick after a catch)
    our_score: int = 0
    their_score: int = 0
    say_msg_size: int = 10
    goalie_max_moves: int = 2
    player_size: float = 0.3
    kick_off_offside: bool = True  # server::forbid_kick_off_offside


@attrs.frozen
class Handled:
    """The outcome of one datagram: replies to send now (in order), replies to send right
    after the next sense_body, every command that ran, and the body command of the cycle if
    this datagram set it."""

    now: tuple = ()
    after_sense_body: tuple = ()
    commands: tuple = ()
    body: object | None = None
    sense_body_requested: bool = False


@attrs.define
class Counters:
    """The counters sense_body reports, counted as rcssserver counts them."""

    kick: int = 0
    dash: int = 0
    turn: int = 0
    say: int = 0
    turn_neck: int = 0
    catch: int = 0
    move: int = 0
    change_view: int = 0
    change_focus: int = 0
    arm: int = 0  # pointto
    focus: int = 0  # attentionto
    tackle: int = 0


@attrs.define
class PlayerSession:
    slot: Slot
    _state: SessionState = SessionState.CONNECTED
    counters: Counters = attrs.Factory(Counters)
    view_width: str = "normal"
    view_quality: str = "high"
    synch_see: bool = False
    gaussian_see: bool = False
    compression: int = 0
    focus_target: tuple[str, int] | None = None
    #: where the player stands and faces for hearing (``--relay-say``): its initial place,
    #: moved by its moves; its body turned by its turns at the cycle's end (the daemon does
    #: not simulate dashes). rcssserver's hear direction is from the committed body angle.
    pos: tuple[float, float] | None = None
    body_dir: float = 0.0
    _turn: float = 0.0
    #: ``(ear ...)``: per side, whether full and short messages are heard (v8+; rcssserver's
    #: defaults: complete on, partial off)
    ear_complete: dict = attrs.Factory(lambda: {"l": True, "r": True})
    ear_partial: dict = attrs.Factory(lambda: {"l": False, "r": False})
    pointing: tuple[float, float] | None = None
    clang: tuple[int, int] | None = None
    done: bool = False  # synch mode: (done) received this cycle
    # per-cycle
    body_done: bool = False
    neck_done: bool = False
    goalie_moves_since_catch: int = 0
    silent_cycles: int = 0  # cycles in a row without a body command
    _body_this_cycle: object | None = None
    _neck_this_cycle: float = 0.0
    #: the turn_neck moment run in the cycle :meth:`new_cycle` last closed (0: none)
    last_neck: float = 0.0

    def __attrs_post_init__(self) -> None:
        if self.slot.version >= 18:
            self.synch_see = True  # Player::initObservationMode
        if self.pos is None:
            self.pos = initial_position(self.slot.side, self.slot.unum)

    @property
    def version(self) -> int:
        return self.slot.version

    # -- the state table ------------------------------------------------------------------

    @property
    def state(self) -> SessionState:
        """Read-only: only :meth:`transition` changes it."""
        return self._state

    def transition(self, event: str) -> SessionState:
        """The one place the state changes, by the table; anything else raises."""
        new = TRANSITIONS.get((self._state, event))
        if new is None:
            raise ValueError(
                f"session of {self.slot.team} {self.slot.unum}: no {event!r} in state {self._state.value}"
            )
        self._state = new
        return new

    @property
    def gone(self) -> bool:
        return self._state is SessionState.GONE

    # -- cycles ---------------------------------------------------------------------------

    def new_cycle(self) -> object | None:
        """Close the cycle: returns its body command (None if none) and clears the per-cycle
        flags."""
        body = self._body_this_cycle
        if self._turn:
            self.body_dir = (self.body_dir + self._turn + 180.0) % 360.0 - 180.0
            self._turn = 0.0
        self.silent_cycles = 0 if body is not None else self.silent_cycles + 1
        self._body_this_cycle = None
        self.last_neck, self._neck_this_cycle = self._neck_this_cycle, 0.0
        self.body_done = False
        self.neck_done = False
        self.done = False
        return body

    def sense_body_text(self, template, time: int) -> str:
        """The problem's body sense as this player must see it, formatted: the counters, the
        view mode and the focus follow the player's own commands (rcssserver's rules).
        ``template`` is the problem's :class:`SenseBodyTemplate` for this player's version."""
        c = self.counters
        return template.format(
            time,
            self.view_quality,
            self.view_width,
            (
                c.kick,
                c.dash,
                c.turn,
                c.say,
                c.turn_neck,
                c.catch,
                c.move,
                c.change_view,
                c.change_focus,
            ),
            c.arm,
            self.focus_target,
            c.focus,
            c.tackle,
        )

    # -- commands -------------------------------------------------------------------------

    def handle(self, dg: PlayerDatagram, ctx: CycleContext) -> Handled:
        """Run one datagram, as ``Player::parseMsg`` and the command methods do."""
        if self.state is SessionState.GONE or dg.empty:
            return Handled()
        now: list = list(dg.replies_before(self.version))
        later: list = []
        ran: list = []
        body = None
        requested = False
        for cmd in dg.commands:
            result = self._run(cmd, ctx, now, later)
            ran.append(cmd)
            if result is Ran.BODY:
                body = cmd
            elif result is Ran.SENSE_BODY:
                requested = True
            if self.state is SessionState.GONE:
                break
        now.extend(dg.replies_after())
        return Handled(tuple(now), tuple(later), tuple(ran), body, requested)

    def _run(self, cmd, ctx: CycleContext, now: list, later: list) -> Ran | None:
        """Run one command (its rule from :data:`_COMMANDS`); says :attr:`Ran.BODY` when it
        was the cycle's body command and :attr:`Ran.SENSE_BODY` when it asked for one."""
        t = type(cmd)
        if t in BODY_COMMANDS:
            if self.body_done:
                return None
            return self._body(cmd, ctx, now)
        return _COMMANDS[t](self, cmd, ctx, now, later)

    def _turn_neck(self, cmd, ctx, now, later) -> None:
        if not self.neck_done:
            self.neck_done = True
            self.counters.turn_neck += 1
            self._neck_this_cycle = float(cmd.moment)

    def _change_view(self, cmd, ctx, now, later) -> None:
        if self.synch_see and cmd.quality is not None and cmd.quality != "high":
            return
        self.view_width = cmd.width
        self.view_quality = cmd.quality or "high"
        self.counters.change_view += 1

    def _change_focus(self, cmd, ctx, now, later) -> None:
        self.counters.change_focus += 1

    def _say(self, cmd, ctx, now, later) -> None:
        if len(cmd.message) > ctx.say_msg_size:
            return
        self.counters.say += 1
        echo = Hear(ctx.time, "self", cmd.message)
        if self.version >= 8:
            later.append(echo)  # labelled with the next cycle by the daemon
        else:
            now.append(echo)

    def _sense_body_request(self, cmd, ctx, now, later) -> Ran:
        return Ran.SENSE_BODY

    def _score(self, cmd, ctx, now, later) -> None:
        now.append(Score(ctx.time, ctx.our_score, ctx.their_score))

    def _clang(self, cmd, ctx, now, later) -> None:
        self.clang = (cmd.min_version, cmd.max_version)
        now.append(Ok("clang", f"(ver {cmd.min_version} {cmd.max_version})"))

    def _synch_see(self, cmd, ctx, now, later) -> None:
        self.synch_see = True
        self.view_quality = "high"
        now.append(Ok("synch_see"))

    def _gaussian_see(self, cmd, ctx, now, later) -> None:
        self.gaussian_see = True
        now.append(Ok("gaussian_see"))

    def _compression(self, cmd, ctx, now, later) -> None:
        if 0 <= cmd.level <= 9:
            now.append(Ok("compression", str(cmd.level)))
            self.compression = cmd.level

    def _point_to(self, cmd, ctx, now, later) -> None:
        self.pointing = (cmd.distance, cmd.direction) if cmd.on else None
        if cmd.on:
            self.counters.arm += 1

    def _attention_to(self, cmd, ctx, now, later) -> None:
        if not cmd.on:
            self.focus_target = None
            self.counters.focus += 1
            return
        side = self._side_of(cmd.team)
        if side is not None:
            self.focus_target = (side, cmd.unum)
            self.counters.focus += 1

    def _done(self, cmd, ctx, now, later) -> None:
        self.done = True

    def _bye(self, cmd, ctx, now, later) -> None:
        self.transition("gone")

    def _ear(self, cmd, ctx, now, later) -> None:
        """Remembered, no reply (Player::ear, AudioSenderPlayerv8::setEar)."""
        side = None if cmd.team is None else self._side_of(cmd.team)
        if cmd.team is not None and side is None:
            return  # a team it does not know of
        for s in ("l", "r") if side is None else (side,):
            if cmd.mode != "p":
                self.ear_complete[s] = cmd.on
            if cmd.mode != "c":
                self.ear_partial[s] = cmd.on

    def _side_of(self, team: str) -> str | None:
        mine = self.slot.side
        other = "r" if mine == "l" else "l"
        if team == "our":
            return mine
        if team == "opp":
            return other
        if team in ("l", "r"):
            return team
        return mine if team == self.slot.team else None

    def _body(self, cmd, ctx: CycleContext, now: list) -> Ran | None:
        c = self.counters
        t = type(cmd)
        if t is Move:
            if ctx.play_mode in _MOVE_MODES:
                if (
                    ctx.play_mode == "before_kick_off"
                    and ctx.kick_off_offside
                    and cmd.x >= -ctx.player_size
                ):
                    now.append(Warning("moving_to_opponent_field"))
            elif ctx.play_mode in ("free_kick_l", "free_kick_r") and ctx.caught_ball:
                if self.goalie_moves_since_catch < ctx.goalie_max_moves:
                    self.goalie_moves_since_catch += 1
                else:
                    now.append(Error("too_many_moves"))
            else:
                return None  # not executed: no count, the body command stays free
            c.move += 1
            sign = 1.0 if self.slot.side == "l" else -1.0
            self.pos = (cmd.x * sign, cmd.y * sign)
        elif t is Dash:
            c.dash += 1
        elif t is Turn:
            c.turn += 1
            self._turn = max(-180.0, min(180.0, float(cmd.moment)))  # at speed 0
        elif t is Kick or t is LongKick:
            if ctx.play_mode not in _NO_KICK_MODES and ctx.ball_kickable:
                c.kick += 1
        elif t is Catch:
            if self.slot.goalie and ctx.play_mode == "play_on":
                c.catch += 1
                self.goalie_moves_since_catch = 0
        elif t is Tackle:
            c.tackle += 1
        self.body_done = True
        self._body_this_cycle = cmd
        return Ran.BODY


#: each non-body command's rule, by its event type
_COMMANDS = MappingProxyType(
    {
        TurnNeck: PlayerSession._turn_neck,
        ChangeView: PlayerSession._change_view,
        ChangeFocus: PlayerSession._change_focus,
        Say: PlayerSession._say,
        SenseBodyRequest: PlayerSession._sense_body_request,
        ScoreRequest: PlayerSession._score,
        Clang: PlayerSession._clang,
        SynchSee: PlayerSession._synch_see,
        GaussianSee: PlayerSession._gaussian_see,
        Compression: PlayerSession._compression,
        PointTo: PlayerSession._point_to,
        AttentionTo: PlayerSession._attention_to,
        Done: PlayerSession._done,
        Bye: PlayerSession._bye,
        Ear: PlayerSession._ear,
    }
)
