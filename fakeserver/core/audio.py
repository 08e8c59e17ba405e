"""Relaying a player's ``say`` to the others (``--relay-say``), sans-IO, by rcssserver's
hearing rules (``audio.cpp``, ``Player::canHearFullFrom``, ``Stadium::sendPlayerAudio``).

A problem's hear normally comes from its sequence, so relaying is a choice, off by default.
With it, every other connected player hears what a player says as rcssserver would have it
hear it:

* only within ``audio_cut_dist`` (50 m) of the speaker;
* a listener hears at most ``hear_max`` full messages from each team, regaining ``hear_inc``
  a cycle and spending ``hear_decay`` a message (1, 1, 1 by default: one message from its own
  team and one from the other a cycle);
* v1-v7 listeners hear at once, in the speaker's cycle (v1-v6 ``(hear T DIR msg)`` with the
  direction cut to an integer, v7 ``(hear T DIR "msg")`` rounded); beyond the capacity they
  hear nothing;
* v8+ listeners hear at the next cycle, after its sense_body, in random order (the speaker
  of ``attentionto`` first), ``(hear T DIR our UNUM "msg")`` / ``(hear T DIR opp "msg")``;
  beyond the capacity the short forms ``(hear T our UNUM)`` / ``(hear T opp)`` where ``ear``
  has partial messages on for that side (off by default), and only from sides whose ``ear``
  is on;
* the direction is from the listener's body to the speaker. The fake server keeps no shared
  world: positions are the players' initial places off the field, moved by their moves
  (before kick-off rcssserver puts a player standing in the other half anywhere in its own,
  and so does the daemon, with its seed); bodies turn by their turns. Dashes move nobody.
"""

from __future__ import annotations

import math
import random

import attrs

from ..protocol import Hear
from .results import Send

__all__ = [
    "Hearing",
    "direction",
    "heard_now",
    "cache",
    "heard_next_cycle",
    "relay",
    "hearing_cycle",
]


@attrs.define
class Hearing:
    """One listener's audio state."""

    teammate: int = 1  # capacity left for full messages from its own team
    opponent: int = 1
    #: v8+: messages waiting for the next cycle: (speaker side, unum, position, message,
    #: speaker team)
    cached: list = attrs.Factory(list)

    def regain(self, inc: int, most: int) -> None:
        self.teammate = min(most, self.teammate + inc)
        self.opponent = min(most, self.opponent + inc)

    def can_hear(self, own_team: bool, decay: int) -> bool:
        """Capacity is left for a full message from its own team or the other
        (``Player::canHearFullFrom``)."""
        return (self.teammate if own_team else self.opponent) >= decay

    def spend(self, own_team: bool, decay: int) -> bool:
        """Hear one full message, if there is capacity left for it
        (``decrementHearCapacity``)."""
        if not self.can_hear(own_team, decay):
            return False
        if own_team:
            self.teammate -= decay
        else:
            self.opponent -= decay
        return True


def direction(listener_pos, listener_body: float, speaker_pos, rounded: bool) -> int:
    """rcssserver's ``angleFromBody`` in whole degrees: cut toward zero (``Rad2IDeg``) or
    rounded half to even (``Rad2IDegRound``: rint)."""
    dx, dy = speaker_pos[0] - listener_pos[0], speaker_pos[1] - listener_pos[1]
    a = math.degrees(math.atan2(dy, dx)) - listener_body
    if a < -180.0:  # normalize_angle: -180 and 180 both stay as they are
        a += 360.0
    elif a > 180.0:
        a -= 360.0
    return int(round(a)) if rounded else int(a)


def _in_reach(a, b, cut: float) -> bool:
    return (a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 <= cut * cut


def heard_now(listener, speaker, message: str, hearing: Hearing, params) -> Hear | None:
    """A v1-v7 listener: the hear it gets at once, or None (out of reach, no capacity)."""
    if not _in_reach(listener.pos, speaker.pos, params["audio_cut_dist"]):
        return None
    if not hearing.spend(listener.team == speaker.team, params["hear_decay"]):
        return None
    dir_ = direction(listener.pos, listener.body_dir, speaker.pos, rounded=listener.version >= 7)
    return Hear(listener.wire_time, "player", message, float(dir_))


def cache(listener, speaker, message: str, hearing: Hearing, params) -> None:
    """A v8+ listener: what it will hear at the next cycle (AudioSenderPlayerv8)."""
    side = speaker.side
    if not _in_reach(listener.pos, speaker.pos, params["audio_cut_dist"]):
        return
    if not (listener.ear_complete[side] or listener.ear_partial[side]):
        return  # ear off for that side: never cached
    hearing.cached.append((side, speaker.unum, speaker.pos, message, speaker.team))


def heard_next_cycle(listener, hearing: Hearing, params, rng: random.Random) -> list[Hear]:
    """A v8+ listener's cached messages, as it hears them at the new cycle."""
    out: list[Hear] = []
    msgs = hearing.cached
    hearing.cached = []
    focus = listener.focus_target
    ls = listener
    while msgs:
        mine = [i for i, m in enumerate(msgs) if focus is not None and (m[0], m[1]) == focus]
        pool = mine or range(len(msgs))
        side, unum, pos, message, team = msgs.pop(list(pool)[rng.randrange(len(pool))])
        own = team == listener.team
        if hearing.can_hear(own, params["hear_decay"]):  # a full one, if complete ones are heard
            if ls.ear_complete[side]:
                hearing.spend(own, params["hear_decay"])
                dir_ = float(direction(ls.pos, ls.body_dir, pos, rounded=False))
                out.append(Hear(listener.wire_time, "player", message, dir_, "our" if own else "opp", unum if own else None))
        elif ls.ear_partial[side]:
            out.append(Hear(listener.wire_time, "player", None, None, "our" if own else "opp", unum if own else None))
    return out


def relay(live, speaker, message: str, params, rng: random.Random) -> list:
    """What a say makes the other live clients hear: v1-v7 at once (the sends returned),
    v8+ cached for the next cycle. The listeners in random order, as rcssserver shuffles
    them."""
    out = []
    listeners = [c for c in live if c is not speaker and not c.session.gone]
    rng.shuffle(listeners)
    said_by = speaker.listener()
    for c in listeners:
        if c.slot.version >= 8:
            cache(c.listener(), said_by, message, c.hearing, params)
            continue
        hear = heard_now(c.listener(), said_by, message, c.hearing, params)
        if hear is not None:
            out.append(Send(c.id, c.addr, c.conn.send(hear)))
    return out


def hearing_cycle(live, params, rng: random.Random) -> list:
    """The cycle's step for hearing: capacity regained, players placed as rcssserver's
    referee places them before kick-off; returns (client, hears) of the v8+ cached messages
    to deliver after each one's sense_body."""
    due = []
    for c in live:
        s = c.session
        side = s.slot.side
        wrong_half = (side == "l" and s.pos[0] > 0) or (side == "r" and s.pos[0] < 0)
        if c.showing.play_mode == "before_kick_off" and params["forbid_kick_off_offside"] and wrong_half:
            # Referee::placePlayersInTheirField: anywhere in its own half
            x = rng.uniform(0.0, 52.5)
            s.pos = (-x if side == "l" else x, rng.uniform(-34.0, 34.0))
        c.hearing.regain(params["hear_inc"], params["hear_max"])
        if c.slot.version >= 8 and c.hearing.cached:
            due.append((c, heard_next_cycle(c.listener(), c.hearing, params, rng)))
    return due
