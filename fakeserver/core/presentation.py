"""What one client is sent in a cycle: the problem of its sequence, or the idle scene.

Sans-IO like the rest of the core: every function returns the datagrams (bytes) to send to
the client, in order, and changes only the client's presentation state (what play mode it
last heard, what see it was last shown, its view schedule).

Per cycle and client (rcssserver's order within a cycle): the referee's play mode where it
changed, the sense_body (counters, view mode and focus as the player's own commands left
them), the replies due after it (the v8+ own hear), the problem's hears, and the see: right
after the sense_body for synch-see players, at the cycle's visual checks for the others (or
at the problem's own offset where the sequence's timing is ``recorded``).
"""

from __future__ import annotations

import attrs

from sequences.field import initial_position
from sequences.problem import Problem
from sequences.scene import BodySense

from ..bridge.render import hear_event, sense_body_event
from ..bridge.view import see_from
from ..protocol import Hear, SenseBodyTemplate, format_sense_body, play_mode_of
from .clock import visual_checks_in_cycle
from .feeding import see_tail

__all__ = ["Presenter"]


@attrs.define
class Presenter:
    """The idle scene's prepared texts, shared by every client (keyed by version, side,
    unum and view cone), and the presentation of a cycle to one client."""

    _idle_body: object = attrs.Factory(lambda: sense_body_event(0, BodySense(capacity=130600.0)))
    _idle_templates: dict = attrs.Factory(dict)
    _idle_tails: dict = attrs.Factory(dict)

    # -- what is shown ---------------------------------------------------------------------

    @staticmethod
    def problem(client) -> Problem | None:
        if client.presenting is None:
            return None
        feed, step = client.presenting
        return feed.problems[step]

    @staticmethod
    def timing_follows(client) -> bool:
        """Sees follow the agent's own view schedule (else: as the sequence recorded them)."""
        return client.feed is None or client.feed.sequence.header.timing == "follow"

    # -- the parts of a cycle ---------------------------------------------------------------

    def head(self, client, wire_time: int) -> list[bytes]:
        """The referee's play mode where it changed, and the sense_body."""
        out: list[bytes] = []
        problem = self.problem(client)
        mode = problem.play_mode if problem is not None else client.heard_mode
        if (
            problem is not None
            and client.presenting[1] == 0
            and client.feed.sequence.header.start_play_mode
        ):
            mode = client.feed.sequence.header.start_play_mode
        client.play_mode = mode
        client.ball_dist = (
            client.presenting[0].ball_dist(client.presenting[1]) if problem is not None else None
        )
        if mode != client.heard_mode:
            # unless the problem's own hear announces it (rcssserver's goal_l_2 for goal_l)
            announced = problem is not None and any(
                h.sender == "referee" and play_mode_of(h.message) == mode
                for h in problem.scene.heard
            )
            if not announced:
                out.append(client.conn.send(Hear(wire_time, "referee", mode)))
            client.heard_mode = mode
        out.append(self.sense_body(client, wire_time))
        return out

    def rest(self, client, cycle: int, wire_time: int) -> list[bytes]:
        """What follows the sense_body: replies due after it, the problem's hears, and the
        see for synch-see players."""
        out: list[bytes] = []
        problem = self.problem(client)
        for event in client.after_sense_body:
            out.append(client.conn.send(attrs.evolve(event, time=wire_time)))
        client.after_sense_body.clear()
        if problem is not None:
            for h in problem.scene.heard:
                out.append(client.conn.send(hear_event(wire_time, h)))
        session = client.session
        if session.synch_see:
            if self.timing_follows(client):
                if client.view_clock.sees_in_cycle(
                    cycle, True, session.view_width, session.view_quality
                ):
                    out.append(self.see(client, wire_time))
            elif problem is not None and problem.scene.objects is not None:
                out.append(self.see(client, wire_time))
        return out

    def classic_sees(self, client, cycle: int) -> list[float]:
        """Offsets (ms into the cycle) of the client's classic sees: at the visual checks
        where its view mode makes one due, or, for recorded timing, at the problem's own
        offset."""
        s = client.session
        if s.synch_see:
            return []
        if self.timing_follows(client):
            return client.view_clock.sees_in_cycle(cycle, False, s.view_width, s.view_quality)
        problem = self.problem(client)
        if problem is None or problem.scene.objects is None:
            return []
        if problem.see_offset_ms is not None:
            return [problem.see_offset_ms]
        return visual_checks_in_cycle(cycle)[:1]

    # -- messages ---------------------------------------------------------------------------

    def sense_body(self, client, wire_time: int) -> bytes:
        version = client.slot.version
        if client.presenting is not None:
            feed, step = client.presenting
            if not self.timing_follows(client):  # as recorded
                event = attrs.evolve(feed.base_sense_body(step), time=wire_time)
                return client.conn.send_text(format_sense_body(event, version))
            template = feed.sense_body_template(step, version)
        else:
            template = self._idle_templates.get(version)
            if template is None:
                template = SenseBodyTemplate.of(self._idle_body, version)
                self._idle_templates[version] = template
        # the counters, view mode and focus as the player's own commands left them
        return client.conn.send_text(client.session.sense_body_text(template, wire_time))

    def see(self, client, wire_time: int) -> bytes:
        version = client.slot.version
        low = client.session.view_quality == "low"
        tail = None
        if client.presenting is not None:
            feed, step = client.presenting
            tail = feed.tail(step, version, low)
            if tail is None:  # no see in this problem: the world as last shown
                tail = client.last_see_tail
            else:
                client.last_see_tail = tail
        if tail is None:
            tail = self.idle_tail(client)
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
