"""What one client is sent in a cycle: the problem of its sequence, or the idle scene.

Sans-IO like the rest of the core: each of :class:`Presenter`'s methods that make a part of
the cycle returns the datagrams (bytes) to send to the client, in order, and changes only
what the client is shown (its :class:`~.client.Showing`: its wire time, the play mode it
last heard, the see it was last shown, the hears due after its sense_body); this module is
the only writer of that part.

Per cycle and client, in rcssserver's order: the referee's hears that opened the cycle (a new
play mode is announced in the step, just before the sense_body), the sense_body (counters,
view mode and focus as the player's own commands left them), the replies due after it (the
v8+ own hear of the player's ``say``), the problem's other hears, and the see: right after
the sense_body for synch-see players, at the cycle's visual checks for the others. Where the
sequence's timing is ``recorded``, every message of the problem comes at its recorded
offset instead (:meth:`Presenter.later`).

The wire time (:meth:`Presenter.advance_time`) never goes back and stands still where
rcssserver's does: before kick-off, while the client is idle, and where the problem says the
recorded clock stood still.

A recorded ``self`` hear is the echo of what the observed player said then; it is not
replayed: the session echoes what this expert says.
"""

from __future__ import annotations

import attrs
import orjson

from sequences.cases.field import initial_position
from sequences.cases.problem import Problem
from sequences.cases.scene import BodySense
from sequences.cases.seqfile import problem_to_json
from sequences.connecting import closed
from sequences.connecting.physics import BodyParams
from sequences.connecting.world import localise, world_of

from ..bridge.render import hear_event, low_quality, see_tail, sense_body_event
from ..bridge.view import see_from
from ..bridge.world import render_step
from ..protocol import Hear, SenseBodyTemplate, play_mode_of
from ..protocol.timing import visual_checks_in_cycle
from .compiled import Facts
from .results import DueKind

__all__ = ["Presenter", "LoopShown", "IMMEDIATE_MS"]

#: play modes after which rcssserver's game goes on only through a kick-off
KICK_OFF_PENDING = frozenset({"before_kick_off", "goal_l", "goal_r"})
#: play modes a game can be in before its kick-off is taken
NO_KICK_OFF_YET = frozenset(
    {"play_on", "before_kick_off", "kick_off_l", "kick_off_r", "goal_l", "goal_r", "half_time", "time_over"}
)

#: recorded messages this soon after the sense_body go out with it (rcssserver sends a
#: cycle's hears and synch-see see in the same tick as its sense_body)
IMMEDIATE_MS = 3.0


@attrs.frozen(eq=False)
class LoopShown:
    """What a closed loop shows a client in one cycle (:meth:`Presenter.loop`): the scene
    rendered from the loop's observer (None at the target after a loop, shown as recorded),
    its sense_body template for the client's version, the problem as shown and its line
    (for the case record), the ball's distance, and how far the loop's observer stood from
    the planned one (at the target: the recorded one; None where it has no see to say)."""

    scene: object | None
    template: SenseBodyTemplate | None
    problem: tuple | None
    ball_dist: float | None
    observer: float | None


@attrs.define
class Presenter:
    """The idle scene's prepared texts, shared by every client (keyed by version, side,
    unum and view cone), and the presentation of a cycle to one client."""

    _idle_body: object = attrs.Factory(lambda: sense_body_event(0, BodySense(capacity=130600.0)))
    _idle_templates: dict = attrs.Factory(dict)
    _idle_tails: dict = attrs.Factory(dict)
    #: each sequence header's game physics, for its closed loops (by the header's identity)
    _physics: dict = attrs.Factory(dict)

    # -- what is shown ---------------------------------------------------------------------

    @staticmethod
    def problem(client) -> Facts | None:
        """What the problem shown this cycle says (:class:`~.compiled.Facts`), or None."""
        presenting = client.progress.presenting
        if presenting is None:
            return None
        shown, facts = client.showing.lookup
        if shown is not presenting:  # asked several times a cycle: looked up once
            feed, step = presenting
            facts = feed.facts(step)
            client.showing.lookup = (presenting, facts)
        return facts

    @staticmethod
    def timing_follows(client) -> bool:
        """Sees follow the agent's own view schedule (else: each problem's see and hears at
        their recorded offsets). Either way the sense_body's counters and view mode follow the
        agent's own commands, as rcssserver counts them: a recording's counters count the
        observed player's commands since its kick-off, not this expert's."""
        return client.progress.feed is None or client.progress.feed.sequence.header.timing == "follow"

    # -- the parts of a cycle ---------------------------------------------------------------

    @staticmethod
    def advance_time(client) -> int:
        """The client's wire time for the cycle about to be presented (set and returned)."""
        problem = Presenter.problem(client)
        if problem is None:
            if client.progress.kick_off:  # the lead-in's kick-off taken: the clock runs
                client.showing.wire_time += 1
            return client.showing.wire_time  # idle: the clock stands, as before kick-off
        first = client.progress.presenting[1] == 0 and client.progress.answers.held == 0
        if first and client.showing.wire_time == 0 and problem.play_mode == "before_kick_off":
            return 0  # rcssserver's clock starts at the kick-off
        if not first and problem.clock_stopped:
            return client.showing.wire_time
        client.showing.wire_time += 1
        return client.showing.wire_time

    @staticmethod
    def _hears(problem) -> list:
        """The problem's hears to present, in the order they came (a recorded ``self`` echo
        is left out: the session echoes what this expert says)."""
        hears = [h for h in problem.heard if h.sender != "self"]
        return sorted(hears, key=lambda h: 0.0 if h.offset_ms is None else h.offset_ms)

    # -- closed loops -----------------------------------------------------------------------

    def loop(self, client) -> LoopShown | None:
        """What a closed loop shows the client this cycle (made once a problem shown): at a
        closed-loop step (``Facts.closed_loop``), its world from the observer the expert's
        commands moved since the loop began (:mod:`sequences.connecting.closed`: at its first
        step the plan's observer, then each cycle moved by what rcssserver's rules ran in the
        one before); at the problem after a loop, shown as it is, how far the loop's observer
        stood from the recorded one; None elsewhere."""
        presenting = client.progress.presenting
        shows = client.showing
        made_for, shown = shows.loop_shown
        if made_for is presenting:
            return shown
        shown = None
        facts = self.problem(client)
        feed, step = presenting if presenting is not None else (None, -1)
        number, last, running, before = shows.loop
        goes_on = running is not None and feed is not None and number == feed.number and last == step - 1
        if facts is not None and facts.closed_loop:
            problem = feed.problems[step]
            params = self.physics_of(feed)
            script = problem.world
            loop = closed.after(running, client.progress.ran, before, params) if goes_on else closed.begin(
                script, problem.scene.body, params
            )
            shown = self._looped(
                client, problem, script, loop, step, closed.offset(loop, *script.pose[:2]), self._pull(feed, step)
            )
            shows.loop = (feed.number, step, loop, script)
        elif goes_on and facts is not None:  # the problem after a loop
            loop = closed.after(running, client.progress.ran, before, self.physics_of(feed))
            problem: Problem = feed.problems[step]
            pose = localise(problem.scene) if problem.scene.objects is not None else None
            observer = None if pose is None else closed.offset(loop, pose.x, pose.y)
            tolerance = self.loop_target_of(feed)
            if observer is not None and tolerance is not None and observer <= tolerance:
                # its world seen from where the loop's observer stands
                shown = self._looped(client, problem, closed.script_of(world_of(problem.scene, pose)), loop, step, observer)
            else:  # shown as recorded
                shown = LoopShown(None, None, None, None, observer)
            shows.loop = (None, -1, None, None)
        elif running is not None:
            shows.loop = (None, -1, None, None)
        shows.loop_shown = (presenting, shown)
        return shown

    def _pull(self, feed, step: int) -> float:
        """How far a closed step's observer is shown pulled towards the plan's (the header's
        ``loop_pull``, None or 0: not at all): rising to it over the loop, at its last step
        the whole of it, so that a loop arrives where the target was recorded."""
        pull = None
        for k, v in feed.sequence.header.extra:
            if k == "loop_pull":
                pull = float(v)
        if not pull:
            return 0.0
        first, last = step, step
        while first > 0 and feed.facts(first - 1).closed_loop:
            first -= 1
        while last + 1 < len(feed.problems) and feed.facts(last + 1).closed_loop:
            last += 1
        return pull * (step - first + 1) / (last - first + 1)

    @staticmethod
    def _looped(client, problem, script, loop, step: int, observer: float, pull: float = 0.0) -> LoopShown:
        """``script`` shown from the loop's observer (``pull``: that share of the way to the
        plan's), rendered by rcssserver's visual rules for the client (its version, view
        mode, synch see)."""
        session = client.session
        sense = attrs.evolve(problem.scene.body, view_width=session.view_width, view_quality=session.view_quality)
        st = closed.view(loop, script, sense, pull)
        version = client.slot.version
        scene = render_step(st, version, session.synch_see)
        template = SenseBodyTemplate.of(sense_body_event(0, scene.body), version)
        as_shown = attrs.evolve(problem, scene=scene, world=script)
        line = orjson.dumps(problem_to_json(as_shown, step)).decode("utf-8")
        ball = next((o.dist for o in scene.objects or () if o.kind == "ball" and o.dist is not None), None)
        return LoopShown(scene, template, (as_shown, line), ball, observer)

    @staticmethod
    def loop_target_of(feed) -> float | None:
        """How near (m) the loop's observer must stand to the recorded one for the target
        after a loop to be shown from it (the header's ``loop_target``; None: as recorded)."""
        for k, v in feed.sequence.header.extra:
            if k == "loop_target":
                return float(v)
        return None

    def physics_of(self, feed) -> BodyParams:
        """The game physics of a feed's sequence (its header's observed game and player)."""
        header = feed.sequence.header
        params = self._physics.get(id(header))
        if params is None or params[0] is not header:
            if len(self._physics) >= 256:
                self._physics.clear()
            game = dict(header.extra).get("game")
            params = self._physics[id(header)] = (header, BodyParams.from_game(game, header.unum))
        return params[1]

    def head(self, client, wire_time: int) -> list[bytes]:
        """The referee's hears that opened the cycle (a new play mode where no recorded hear
        announces it), and the sense_body."""
        out: list[bytes] = []
        problem = self.problem(client)
        looped = self.loop(client) if problem is not None and (problem.closed_loop or client.showing.loop[2] is not None) else None
        mode = problem.play_mode if problem is not None else client.showing.heard_mode
        if client.progress.kick_off:  # the lead-in's last cycle (:func:`~.sequencing.settle_for`)
            mode = "play_on"
        if (
            problem is not None
            and client.progress.presenting[1] == 0
            and client.progress.feed.sequence.header.start_play_mode
        ):
            mode = client.progress.feed.sequence.header.start_play_mode
        shows = client.showing
        shows.play_mode = mode
        if problem is None:
            shows.ball_dist = None
            shows.kick_runs = None
        else:
            if problem.has_see:  # else the ball is where the last see had it
                shows.ball_dist = client.progress.presenting[0].ball_dist(client.progress.presenting[1])
            # a kick runs, and counts in sense_body, where the recording says it ran on the
            # real server (CMUnited-lineage agents send a kick again when the counter says the
            # last one did not run); the ball moves between sees, so the last see's distance
            # is only the fallback
            shows.kick_runs = client.progress.presenting[0].recorded_kick_ran(client.progress.presenting[1])
            if looped is not None and looped.scene is not None:  # the ball as the loop shows it
                shows.ball_dist = looped.ball_dist
        if mode != client.showing.heard_mode:
            # unless the problem's own hear announces it (rcssserver's goal_l_2 for goal_l)
            announced = problem is not None and any(
                h.sender == "referee" and play_mode_of(h.message) == mode
                for h in problem.heard
            )
            if client.showing.heard_mode in KICK_OFF_PENDING and mode not in NO_KICK_OFF_YET:
                # a sequence opening in play after one that ended before a kick-off: the
                # kick-off taken first, as a game goes (ORCA reads play_on, not free_kick_r)
                out.append(client.conn.send(Hear(wire_time, "referee", "play_on")))
            if not announced:
                out.append(client.conn.send(Hear(wire_time, "referee", mode)))
            shows.heard_mode = mode
        if problem is not None:
            for h in self._hears(problem):
                if h.before_sense_body:
                    out.append(client.conn.send(hear_event(wire_time, h)))
                heard = play_mode_of(h.message) if h.sender == "referee" else None
                if heard is not None:
                    shows.heard_mode = heard  # by the cycle's end the agent has heard it
        out.append(self.sense_body(client, wire_time))
        return out

    @staticmethod
    def after_sense_body(client, events) -> None:
        """Replies the client is sent right after its next sense_body (the session's v8+ own
        hear, hears relayed to it): events whose time is set then."""
        client.showing.after_sense_body.extend(events)

    def rest(self, client, cycle: int, wire_time: int, now=None) -> list[bytes]:
        """What follows the sense_body: replies due after it, the problem's hears, and the
        see for synch-see players (``now``: the shell's clock, where it says: when a held
        problem's see went out)."""
        out: list[bytes] = []
        problem = self.problem(client)
        shows = client.showing
        for event in shows.after_sense_body:
            out.append(client.conn.send(attrs.evolve(event, time=wire_time)))
        shows.after_sense_body.clear()
        if problem is not None:
            follows = self.timing_follows(client)
            for h in self._hears(problem):
                offset = h.offset_ms
                if offset is None or (not h.before_sense_body and (follows or offset <= IMMEDIATE_MS)):
                    out.append(client.conn.send(hear_event(wire_time, h)))
        session = client.session
        if session.synch_see:
            if self.timing_follows(client):
                if client.showing.view_clock.sees_in_cycle(
                    cycle, True, session.view_width, session.view_quality
                ):
                    out.append(self.see(client, wire_time, now))
            elif problem is not None and problem.has_see:
                out.append(self.see(client, wire_time, now))
        return out

    def cycle_ms(self, client) -> float | None:
        """How long the client's cycle lasts where its recorded problem says (recorded
        timing only), else None."""
        problem = self.problem(client)
        if problem is None or self.timing_follows(client):
            return None
        return problem.cycle_ms

    def later(self, client, cycle: int) -> list[tuple[float, DueKind, int]]:
        """What the client is sent later in the cycle, as (offset ms, kind, index): its
        classic sees (``see``, at the visual checks where its view mode makes one due, or,
        for recorded timing, at the problem's own offset) and, for recorded timing, the
        problem's hears that came later than the sense_body (``hear``, index into
        :meth:`_hears`). In time order (a see before a hear of the same offset)."""
        out: list[tuple[float, str, int]] = []
        s = client.session
        problem = self.problem(client)
        follows = self.timing_follows(client)
        if not s.synch_see:
            if follows:
                out += [
                    (t, DueKind.SEE, 0)
                    for t in client.showing.view_clock.sees_in_cycle(
                        cycle, False, s.view_width, s.view_quality
                    )
                ]
            elif problem is not None and problem.has_see:
                offset = problem.see_offset_ms
                out.append((visual_checks_in_cycle(cycle)[0] if offset is None else offset, DueKind.SEE, 0))
        if problem is not None and not follows:
            for i, h in enumerate(self._hears(problem)):
                if h.offset_ms is not None and h.offset_ms > IMMEDIATE_MS:
                    out.append((h.offset_ms, DueKind.HEAR, i))
        out.sort(key=lambda item: (item[0], item[1] is not DueKind.SEE))
        return out

    def later_message(self, client, kind: str, index: int, wire_time: int, now=None) -> bytes | None:
        """The datagram of one of :meth:`later`'s items, made when it is due (``now``: the
        shell's clock, where it says; a held problem's answer comes after its see)."""
        if kind == DueKind.SEE:
            return self.see(client, wire_time, now)
        problem = self.problem(client)
        if problem is None:
            return None
        return client.conn.send(hear_event(wire_time, self._hears(problem)[index]))

    # -- messages ---------------------------------------------------------------------------

    def sense_body(self, client, wire_time: int) -> bytes:
        version = client.slot.version
        if client.progress.presenting is not None:
            feed, step = client.progress.presenting
            made_for, looped = client.showing.loop_shown
            if made_for is client.progress.presenting and looped is not None and looped.template is not None:
                template = looped.template
            else:
                template = feed.sense_body_template(step, version)
        else:
            template = self._idle_templates.get(version)
            if template is None:
                template = SenseBodyTemplate.of(self._idle_body, version)
                self._idle_templates[version] = template
        # the counters, view mode and focus as the player's own commands left them
        return client.conn.send_text(client.session.sense_body_text(template, wire_time))

    def see(self, client, wire_time: int, now=None) -> bytes:
        """The client's see now (``now``: the shell's clock, where it says, for when a held
        problem was first shown)."""
        version = client.slot.version
        low = client.session.view_quality == "low"
        tail = None
        presenting = client.progress.presenting
        shows = client.showing
        if presenting is not None:
            feed, step = presenting
            made_for, looped = shows.loop_shown
            if made_for is presenting and looped is not None and looped.scene is not None:
                objects = looped.scene.objects
                tail = see_tail(low_quality(objects) if low else objects, version)
            else:
                tail = feed.tail(step, version, low)
            if tail is None:  # no see in this problem: the world as last shown in its sequence
                shown_in, last = shows.last_see
                tail = last if shown_in == feed.number else None
            else:
                shows.last_see = (feed.number, tail)
        if tail is None:
            tail = self.idle_tail(client)
        elif shows.seen_for is not presenting:  # a held problem's answer may come from now on
            shows.seen_for, shows.seen_at = presenting, now
        return client.conn.send_text(f"(see {wire_time}{tail}")

    def idle_tail(self, client) -> str:
        """What a player standing at its initial place sees (made when it connects, not in
        its first cycle: 22 of them cost milliseconds)."""
        slot = client.slot
        synch_see = client.session.synch_see
        key = (slot.side, slot.unum, slot.version, synch_see)
        tail = self._idle_tails.get(key)
        if tail is None:
            x, y = initial_position(slot.side, slot.unum)
            objects = see_from(x, y, version=slot.version, synch_see=synch_see)
            tail = self._idle_tails[key] = see_tail(objects, slot.version)
        return tail

