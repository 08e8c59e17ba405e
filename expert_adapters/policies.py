"""The stub agents' policies, callable offline on a list of scenes.

Both are deterministic functions of what they are shown, so the answers a stub must give to
a sequence are known without the network (``answers(policy, scenes)``), and any difference
between those and what came back through the daemon is a daemon fault.

* :class:`ReactivePolicy` (as Krislet): its action is a function of the current see only.
  No ball in view: ``turn 40``. Ball farther than 0.9 m: turn to it when it is more than 10
  degrees off, else ``dash`` with power growing with its distance. Ball within 0.9 m: ``kick
  100`` towards the opponent's goal if it is in view, else straight ahead.
* :class:`MemoryPolicy` (as CMUnited, much smaller): keeps a world model: where it last saw
  the ball, relative to its own body, and how many cycles ago (dead reckoning of its own turns
  and dashes), and a mode with hysteresis (``chase`` becomes ``dribble`` below 1.0 m and only
  goes back above 2.0 m). The same see draws different actions after different histories:
  a ball that came more than 1.5 m nearer since the previous see (and is still beyond 2 m) is
  met at full speed (dash 100); with no ball in view it keeps dashing (40) if the ball was
  within 2.5 m at most 3 cycles ago,
  else turns to where the ball was last seen (for up to 15 cycles); in dribble mode it kicks
  softly (20) where chase mode would dash or kick hard. It plays a formation slot, as real
  agents do: with nothing remembered it searches by turning ``60 + 4 * (unum - 7)`` degrees,
  and it chases with ``unum - 7`` more dash power (as player 7, neither changes), so an
  expert placed at another number than the observed player answers differently.

Scenes are :class:`sequences.cases.scene.Scene` values; a scene without a see (``objects`` None) is
a cycle with nothing new seen.
"""

from __future__ import annotations

from collections.abc import Iterable

import attrs

from sequences.cases.problem import Action
from sequences.cases.scene import Scene

__all__ = ["ReactivePolicy", "MemoryPolicy", "make_policy", "answers"]


def _ball(scene: Scene):
    if not scene.objects:
        return None
    for o in scene.objects:
        if o.kind == "ball" and o.dist is not None:
            return o
    return None


def _goal(scene: Scene, side: str):
    """The opponent's goal (the right goal for a left-side player)."""
    want = ("r",) if side == "l" else ("l",)
    for o in scene.objects or ():
        if o.kind == "goal" and o.marker == want:
            return o
    return None


@attrs.define
class ReactivePolicy:
    side: str = "l"
    name: str = "reactive"

    def act(self, scene: Scene) -> Action:
        ball = _ball(scene)
        if ball is None:
            return Action("turn", (40.0,))
        if ball.dist > 0.9:
            if abs(ball.dir) > 10:
                return Action("turn", (float(ball.dir),))
            return Action("dash", (float(min(100, 20 + round(10 * ball.dist))),))
        goal = _goal(scene, self.side)
        return Action("kick", (100.0, float(goal.dir) if goal else 0.0))

    def reset(self) -> None:
        pass


@attrs.define
class MemoryPolicy:
    side: str = "l"
    unum: int = 7  # its formation slot: where it looks for a ball it has lost
    name: str = "memory"
    mode: str = "chase"
    last_ball: tuple[float, float] | None = None  # (dist, dir relative to the body)
    since: int = 99  # cycles since the ball was seen
    memory_cycles: int = 15

    def reset(self) -> None:
        self.mode, self.last_ball, self.since = "chase", None, 99

    def _forget_motion(self, action: Action) -> None:
        """Dead reckoning: a turn rotates the remembered ball, a dash brings it nearer."""
        if self.last_ball is None:
            return
        d, a = self.last_ball
        if action.name == "turn":
            a = (a - action.args[0] + 180.0) % 360.0 - 180.0
        elif action.name == "dash":
            d = max(0.0, d - action.args[0] / 100.0)
        self.last_ball = (d, a)

    def act(self, scene: Scene) -> Action:
        ball = _ball(scene)
        approach = 0.0  # how much nearer the ball came since the last see of it
        if ball is not None:
            if self.last_ball is not None and self.since == 0:
                approach = self.last_ball[0] - ball.dist
            self.last_ball = (ball.dist, ball.dir)
            self.since = 0
            if self.mode == "chase" and ball.dist < 1.0:
                self.mode = "dribble"
            elif self.mode == "dribble" and ball.dist > 2.0:
                self.mode = "chase"
        else:
            self.since += 1
        if ball is None:
            if self.last_ball is not None and self.since <= 3 and self.last_ball[0] < 2.5:
                action = Action("dash", (40.0,))  # it was just here: keep going
            elif self.last_ball is not None and self.since <= self.memory_cycles:
                action = Action("turn", (float(round(self.last_ball[1])) or 30.0,))
            else:
                action = Action("turn", (60.0 + 4.0 * (self.unum - 7),))
        elif approach > 1.5 and ball.dist > 2.0:
            action = Action("dash", (100.0,))  # the ball comes fast: go and meet it
        elif self.mode == "dribble":
            if ball.dist <= 0.9:
                goal = _goal(scene, self.side)
                action = Action("kick", (20.0, float(goal.dir) if goal else 0.0))
            else:
                action = Action("dash", (30.0,))
        elif abs(ball.dir) > 10:
            action = Action("turn", (float(ball.dir),))
        elif ball.dist > 0.9:
            action = Action("dash", (float(min(100, 20 + round(10 * ball.dist) + self.unum - 7)),))
        else:
            action = Action("kick", (100.0, 0.0))
        self._forget_motion(action)
        return action


def make_policy(name: str, side: str = "l", unum: int = 7):
    """A policy by name, for a player of ``side`` and ``unum`` (its formation slot: the
    memory policy's search turn depends on it)."""
    if name == "reactive":
        return ReactivePolicy(side)
    if name == "memory":
        return MemoryPolicy(side, unum)
    raise ValueError(f"unknown policy {name!r} (reactive, memory)")


def answers(policy, scenes: Iterable[Scene]) -> list[Action]:
    """What the policy answers to ``scenes`` shown in this order, from a fresh start."""
    policy.reset()
    return [policy.act(s) for s in scenes]
