"""The closed loop's physics against rcssserver 19 itself: one player driven with random
dashes (any power and direction), turns and turn_necks on a real rcssserver (synch mode,
play_on set by a trainer, the full state sent to the player), each cycle's next state
predicted by ``sequences.connecting.physics`` from the full state and the command, against
the full state rcssserver sends the next cycle.

Every sixth cycle a trainer puts the ball within the player's reach and the player kicks it
(random power and direction): the ball's next state is checked too. With
``server::player_rand=0``, ``kick_rand=0`` and ``ball_rand=0`` (the default here) the game is
deterministic, so the check is exact up to the full state's quantisation (0.001; stamina a
whole number), but for collisions (a ball kicked through the player), which the physics
does not model; ``--noise`` keeps rcssserver's noise to show what it scatters. Prints the error
distributions and writes bench/results/physics_rcssserver.json.

    RCSSSERVER=/path/to/rcssserver python bench/physics_rcssserver.py [--cycles 300] [--seed 0] [--noise]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sequences.cases.problem import Action  # noqa: E402
from sequences.connecting.physics import Ball, Body, BodyParams, commands_of, step  # noqa: E402

HOST = "127.0.0.1"
_N = r"(-?[\d.]+(?:e-?\d+)?)"
#: the player's own row of a v19 full state: position, velocity, body, neck, then stamina,
#: effort, recovery, capacity
_SELF = re.compile(
    r"\(\(p l 1 [^)]*\) " + " ".join([_N] * 6) + r".*?\(stamina " + " ".join([_N] * 4) + r"\)"
)
#: the ball's row: position, velocity
_BALL = re.compile(r"\(\(b\) " + " ".join([_N] * 4) + r"\)")


def _free_port() -> int:
    """Three consecutive free UDP ports on loopback (player, trainer, online coach)."""
    for _ in range(50):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind((HOST, 0))
            base = s.getsockname()[1]
        if base + 2 < 65535:
            try:
                for k in (1, 2):
                    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as t:
                        t.bind((HOST, base + k))
                return base
            except OSError:
                continue
    raise RuntimeError("no three free UDP ports in a row")


def _command(rng, state) -> tuple[Action, bytes]:
    """A random command (staying in the left half, away from the lines)."""
    x, y, body = state[0], state[1], state[4]
    if x > -8 or x < -45 or abs(y) > 25:  # back towards (-25, 0)
        want = np.degrees(np.arctan2(-y, -25 - x))
        turn = (want - body + 180) % 360 - 180
        a = Action("turn", (float(round(turn)),)) if abs(turn) > 20 else Action("dash", (60.0,))
    else:
        kind = rng.choice(["dash", "dash", "turn", "none"])
        if kind == "dash":
            a = Action("dash", (float(rng.integers(-100, 101)), float(rng.integers(-180, 181))))
        elif kind == "turn":
            a = Action("turn", (float(rng.integers(-180, 181)),))
        else:
            a = Action()
    neck = float(rng.integers(-90, 91)) if rng.random() < 0.5 else 0.0
    if neck:
        a = Action(a.name, a.args, (("turn_neck", (neck,)),))
    text = "" if a.name == "none" else f"({a.name} {' '.join(f'{v:g}' for v in a.args)})"
    if neck:
        text += f"(turn_neck {neck:g})"
    return a, (text + "(done)").encode() + b"\0"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--noise", action="store_true", help="keep rcssserver's player_rand and kick_rand")
    ap.add_argument("--no-kicks", dest="kicks", action="store_false", help="no kicks (a trainer puts the ball at the player's feet for them)")
    ap.add_argument("--rcssserver", default=os.environ.get("RCSSSERVER"))
    args = ap.parse_args()
    if not args.rcssserver:
        print("bench/physics_rcssserver.py: name an rcssserver build with RCSSSERVER or --rcssserver", file=sys.stderr)
        return 2
    port = _free_port()
    opts = [
        f"server::port={port}", f"server::coach_port={port + 1}", f"server::olcoach_port={port + 2}",
        "server::synch_mode=true", "server::fullstate_l=true", "server::coach=true",
        "server::coach_w_referee=true", "server::game_logging=false", "server::text_logging=false",
        "player::player_types=1",
    ] + ([] if args.noise else ["server::player_rand=0", "server::kick_rand=0", "server::ball_rand=0"])  # fmt: skip
    rng = np.random.default_rng(args.seed)
    states, actions, ball_placed, balls_after = [], [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        server = subprocess.Popen([args.rcssserver, *opts], cwd=tmp, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            player = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            trainer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            player.settimeout(2.0)
            trainer.settimeout(2.0)
            deadline = time.monotonic() + 10
            while True:  # the server takes a moment to open its ports
                player.sendto(b"(init T (version 19))\0", (HOST, port))
                try:
                    _data, dedicated = player.recvfrom(8192)
                    break
                except (TimeoutError, ConnectionRefusedError):
                    if time.monotonic() > deadline:
                        raise RuntimeError("rcssserver did not answer") from None
            trainer.sendto(b"(init (version 19))\0", (HOST, port + 1))
            _data, trainer_at = trainer.recvfrom(8192)  # the trainer's own port answers
            player.sendto(b"(move -25 0)\0", dedicated)
            trainer.sendto(b"(change_mode play_on)\0", trainer_at)
            current = None
            for _cycle in range(args.cycles + 5):
                while True:
                    data, _ = player.recvfrom(65536)
                    text = data.rstrip(b"\0").decode("latin-1")
                    if text.startswith("(fullstate") and "(pmode play_on)" in text:
                        m = _SELF.search(text)
                        current = [float(v) for v in m.groups()]
                        ball_now = [float(v) for v in _BALL.search(text).groups()]
                        if states:
                            balls_after.append(ball_now)
                    if text.startswith("(think"):
                        break
                if current is None:
                    player.sendto(b"(done)\0", dedicated)
                    continue
                action, wire = _command(rng, current)
                placed = None
                if args.kicks and len(states) % 6 == 5:
                    # the trainer puts the ball where the player can kick it, and it kicks
                    d = float(rng.uniform(0.4, 1.05))
                    a = np.radians(current[4] + float(rng.uniform(-90, 90)))
                    placed = (current[0] + d * np.cos(a), current[1] + d * np.sin(a))
                    trainer.sendto(f"(move (ball) {placed[0]:.4f} {placed[1]:.4f})\0".encode(), trainer_at)
                    time.sleep(0.002)  # taken before the player's kick
                    action = Action("kick", (float(rng.integers(10, 101)), float(rng.integers(-180, 181))))
                    wire = f"(kick {action.args[0]:g} {action.args[1]:g})(done)\0".encode()
                states.append(current)
                actions.append(action)
                ball_placed.append(placed)
                player.sendto(wire, dedicated)
                current = None
                if len(states) > args.cycles:
                    break
            player.sendto(b"(bye)\0", dedicated)
        finally:
            server.terminate()
            try:
                server.wait(5)
            except subprocess.TimeoutExpired:
                server.kill()
    s = np.array(states)
    params = BodyParams()  # rcssserver's defaults, player type 0
    before = Body.of(x=s[:-1, 0], y=s[:-1, 1], vx=s[:-1, 2], vy=s[:-1, 3], body=s[:-1, 4], neck=s[:-1, 5],
                     stamina=s[:-1, 6], effort=s[:-1, 7], recovery=s[:-1, 8], capacity=s[:-1, 9])  # fmt: skip
    after, _ = step(before, commands_of(actions[:-1]), params)
    nxt = s[1:]
    errors = {
        "position (m)": np.hypot(after.x - nxt[:, 0], after.y - nxt[:, 1]),
        "velocity (m/cycle)": np.hypot(after.vx - nxt[:, 2], after.vy - nxt[:, 3]),
        "body (deg)": np.abs((after.body - nxt[:, 4] + 180) % 360 - 180),
        "neck (deg)": np.abs(after.neck - nxt[:, 5]),
        "stamina": np.abs(after.stamina - nxt[:, 6]),
        "effort": np.abs(after.effort - nxt[:, 7]),
        "capacity": np.abs(after.capacity - nxt[:, 9]),
    }
    kicked = [i for i in range(len(actions) - 1) if ball_placed[i] is not None and i < len(balls_after)]
    if kicked:
        k = np.array(kicked)
        placed = np.array([ball_placed[i] for i in kicked])
        ball = Ball.of(placed[:, 0], placed[:, 1])
        one = Body.of(x=s[k, 0], y=s[k, 1], vx=s[k, 2], vy=s[k, 3], body=s[k, 4], neck=s[k, 5],
                      stamina=s[k, 6], effort=s[k, 7], recovery=s[k, 8], capacity=s[k, 9])  # fmt: skip
        _, moved = step(one, commands_of([actions[i] for i in kicked]), params, ball)
        seen = np.array([balls_after[i] for i in kicked])
        errors["ball after a kick (m)"] = np.hypot(moved.x - seen[:, 0], moved.y - seen[:, 1])
        errors["ball velocity (m/cycle)"] = np.hypot(moved.vx - seen[:, 2], moved.vy - seen[:, 3])
    names = np.array([a.name for a in actions[:-1]])
    print(f"rcssserver 19, player_rand {'0.1 (its default)' if args.noise else '0'}: {len(names)} cycles "
          f"({', '.join(f'{n} {int((names == n).sum())}' for n in ('dash', 'turn', 'kick', 'none'))}), seed {args.seed}")
    print("  |predicted - rcssserver's next full state|: median / p90 / p99 / max")
    out = {"cycles": int(len(names)), "noise": args.noise, "seed": args.seed, "errors": {}}
    for name, e in errors.items():
        row = {k: float(v) for k, v in zip(("median", "p90", "p99", "max"), np.percentile(e, [50, 90, 99, 100]), strict=True)}
        row["within_0.01"] = int((e <= 0.01).sum())
        row["of"] = int(e.size)
        out["errors"][name] = row
        print(f"    {name:24s} {row['median']:.4f} / {row['p90']:.4f} / {row['p99']:.4f} / {row['max']:.4f}"
              f"   ({row['within_0.01']} of {row['of']} within 0.01)")
    results = ROOT / "bench" / "results"
    results.mkdir(exist_ok=True)
    path = results / f"physics_rcssserver{'_noise' if args.noise else ''}.json"
    path.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
