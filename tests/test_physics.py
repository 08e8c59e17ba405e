"""The closed loop's physics (``sequences.connecting.physics``): rcssserver 19's rules for a
body moved by its own commands and a kicked ball, checked by hand-worked cycles, against a
plain one-row reference, and against recorded games (``sequences.experiments.physics_check``)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sequences.cases.problem import Action
from sequences.connecting.physics import Ball, Body, BodyParams, commands_of, sensed, step
from sequences.experiments.physics_check import check_casebase, summary

P = BodyParams()


def _one(action, params=P, **state):
    body = Body.of(**{"x": 0.0, "y": 5.0, "vx": 0.0, "vy": 0.0, "body": 0.0, "neck": 0.0,
                      "stamina": 8000.0, "effort": 1.0, **state})
    return step(body, commands_of([action]), params)[0]


def test_a_dash_from_rest_as_rcssserver_moves_it():
    after = _one(Action("dash", (100.0,)), stamina=7000.0)
    # accel 100 * 0.006 = 0.6 m; moved 0.6; the velocity after the decay 0.24
    assert after.x[0] == pytest.approx(0.6) and after.vx[0] == pytest.approx(0.24)
    # 100 used, 45 back
    assert after.stamina[0] == pytest.approx(7000.0 - 100.0 + 45.0)
    # rcssserver 19's min_dash_power is 0: a negative power does nothing (stamina comes back)
    none = _one(Action("dash", (-100.0,)), stamina=7000.0)
    assert none.x[0] == 0.0 and none.stamina[0] == pytest.approx(7045.0)
    # where a game allows it, backwards at -100: 200 used, 0.6 backwards
    back = _one(Action("dash", (-100.0,)), BodyParams(min_dash_power=-100.0), stamina=7000.0)
    assert back.x[0] == pytest.approx(-0.6) and back.stamina[0] == pytest.approx(7000.0 - 200.0 + 45.0)
    # sideways: side_dash_rate 0.4 of the power, along the body turned by 90 degrees
    side = _one(Action("dash", (100.0, 90.0)))
    assert side.y[0] - 5.0 == pytest.approx(0.24) and abs(side.x[0]) < 1e-9
    # the top speed holds: running at 1.0 m a cycle (0.4 after the decay), a full dash
    fast = _one(Action("dash", (100.0,)), vx=0.4)
    assert fast.x[0] == pytest.approx(1.0) and fast.vx[0] == pytest.approx(0.4)


def test_a_turn_is_slowed_by_the_speed_and_the_neck_is_bounded():
    assert _one(Action("turn", (60.0,))).body[0] == pytest.approx(60.0)
    # 0.2 m a cycle: 60 / (1 + 5 * 0.2) = 30
    assert _one(Action("turn", (60.0,)), vx=0.2).body[0] == pytest.approx(30.0)
    assert _one(Action("turn", (400.0,))).body[0] == pytest.approx(180.0 - 360.0)  # maxmoment
    neck = _one(Action("dash", (0.0,), others=(("turn_neck", (70.0,)),)), neck=40.0)
    assert neck.neck[0] == pytest.approx(90.0)  # maxneckang


def test_a_kick_accelerates_a_kickable_ball_only():
    body = Body.of(x=0.0, y=0.0, vx=0.0, vy=0.0, body=0.0, neck=0.0, stamina=8000.0, effort=1.0)
    near = Ball.of([0.5], [0.0])
    _, ball = step(body, commands_of([Action("kick", (100.0, 0.0))]), P, near)
    # 100 * 0.027 * (1 - 0 - 0.25 * (0.5 - 0.385) / 0.7) = 2.589, then the decay
    eff = 100 * 0.027 * (1 - 0.25 * (0.5 - 0.3 - 0.085) / 0.7)
    assert ball.x[0] == pytest.approx(0.5 + eff) and ball.vx[0] == pytest.approx(eff * 0.94)
    far = Ball.of([2.0], [0.0], [0.5], [0.0])
    _, rolled = step(body, commands_of([Action("kick", (100.0, 0.0))]), P, far)
    assert rolled.x[0] == pytest.approx(2.5) and rolled.vx[0] == pytest.approx(0.47)


def _reference(s: dict, a: Action, p: BodyParams) -> dict:
    """One row, step by step as ``player.cpp`` reads."""
    s = dict(s)
    if a.name == "turn":
        m = min(max(a.args[0], p.min_moment), p.max_moment)
        s["body"] = (s["body"] + m / (1 + p.inertia_moment * math.hypot(s["vx"], s["vy"])) + 180) % 360 - 180
    ax = ay = 0.0
    if a.name == "dash":
        power = min(max(a.args[0], p.min_dash_power), p.max_dash_power)
        d = a.args[1] if len(a.args) > 1 else 0.0
        d = round(min(max(d, p.min_dash_angle), p.max_dash_angle))
        need = -2 * power if power < 0 else power
        if need < 1e-5:  # "no dash effect"
            need = 0.0
        need = min(need, s["stamina"] + p.extra_stamina)
        s["stamina"] = max(0.0, s["stamina"] - need)
        used = -need / 2 if power < 0 else need
        ad = abs(d)
        rate = (p.back_dash_rate - (p.back_dash_rate - p.side_dash_rate) * (1 - (ad - 90) / 90)) if ad > 90 else (p.side_dash_rate + (1 - p.side_dash_rate) * (1 - ad / 90))
        mag = abs(s["effort"] * used * rate * p.dash_power_rate)
        sign = -1 if used < 0 else 1
        ax = sign * mag * math.cos(math.radians(s["body"] + d))
        ay = sign * mag * math.sin(math.radians(s["body"] + d))
    neck = next((args[0] for name, args in a.others if name == "turn_neck"), 0.0)
    s["neck"] = min(max(s["neck"] + min(max(neck, p.min_neck_moment), p.max_neck_moment), p.min_neck_angle), p.max_neck_angle)
    if ax or ay:
        acc = math.hypot(ax, ay)
        if acc > p.player_accel_max:
            ax, ay = ax * p.player_accel_max / acc, ay * p.player_accel_max / acc
        s["vx"] += ax
        s["vy"] += ay
        v = math.hypot(s["vx"], s["vy"])
        if v > p.player_speed_max:
            s["vx"], s["vy"] = s["vx"] * p.player_speed_max / v, s["vy"] * p.player_speed_max / v
    s["x"] += s["vx"]
    s["y"] += s["vy"]
    s["vx"] *= p.player_decay
    s["vy"] *= p.player_decay
    if s["stamina"] <= p.recover_dec_thr * p.stamina_max:
        s["recovery"] = max(p.recover_min, s["recovery"] - p.recover_dec) if s["recovery"] > p.recover_min else max(s["recovery"], p.recover_min)
    if s["stamina"] <= p.effort_dec_thr * p.stamina_max:
        s["effort"] = max(p.effort_min, s["effort"] - p.effort_dec) if s["effort"] > p.effort_min else max(s["effort"], p.effort_min)
    if s["stamina"] >= p.effort_inc_thr * p.stamina_max and s["effort"] < p.effort_max:
        s["effort"] = min(p.effort_max, s["effort"] + p.effort_inc)
    inc = min(s["recovery"] * p.stamina_inc_max, p.stamina_max - s["stamina"], s["capacity"])
    s["capacity"] = max(0.0, s["capacity"] - inc)
    s["stamina"] = min(s["stamina"] + inc, p.stamina_max)
    return s


_actions = st.one_of(
    st.builds(lambda p, d: Action("dash", (p, d)), st.floats(-150, 150), st.floats(-200, 200)),
    st.builds(lambda m: Action("turn", (m,)), st.floats(-250, 250)),
    st.builds(lambda n: Action("none", (), (("turn_neck", (n,)),)), st.floats(-200, 200)),
    st.just(Action()),
)
_states = st.fixed_dictionaries({
    "x": st.floats(-50, 50), "y": st.floats(-30, 30), "vx": st.floats(-0.5, 0.5), "vy": st.floats(-0.5, 0.5),
    "body": st.floats(-180, 179.9), "neck": st.floats(-90, 90), "stamina": st.floats(0, 8000),
    "effort": st.floats(0.6, 1.0), "recovery": st.floats(0.5, 1.0), "capacity": st.floats(0, 130600),
})


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(_states, _actions), min_size=1, max_size=12))
@pytest.mark.parametrize("params", [P, BodyParams(min_dash_power=-100.0)], ids=["rcssserver19", "back-dash"])
def test_the_array_step_is_the_plain_one_row_by_row(params, rows):
    body = Body.of(**{k: [s[k] for s, _a in rows] for k in rows[0][0]})
    after, _ = step(body, commands_of([a for _s, a in rows]), params)
    for i, (s, a) in enumerate(rows):
        want = _reference(s, a, params)
        for k, v in want.items():
            got = float(getattr(after, k)[i])
            if k == "body":
                assert abs((got - v + 180) % 360 - 180) < 1e-6, (k, got, v, a)
            else:
                assert got == pytest.approx(v, abs=1e-6), (k, got, v, a)


def test_the_sense_body_says_speed_and_its_direction_relative_to_the_head():
    body = Body.of(x=0.0, y=0.0, vx=0.0, vy=0.3, body=30.0, neck=20.0, stamina=8000.0, effort=1.0)
    s = sensed(body)
    assert float(s["speed"]) == 0.3 and float(s["speed_dir"]) == 40.0 and float(s["head_angle"]) == 20.0


@pytest.mark.parametrize("trace", ["helios_base_l_7", "orca_l_7", "trilearn_l_7"])
def test_the_physics_predicts_recorded_next_cycles(trace, data_dir, tmp_path):
    """From each play_on cycle of a recorded game and the command sent in it, the next
    cycle's sense_body and pose: far closer than holding the state, the stamina exact."""
    from fakeserver.bridge.importer import import_trace

    episode, _ = import_trace(data_dir / f"{trace}.jsonl.gz")
    from sequences.cases.case import CaseBase

    errors = check_casebase(CaseBase((episode,)))
    s = summary(errors)
    assert s["stamina"]["physics"]["pairs"] > 1000
    assert s["stamina"]["physics"]["within"] >= 0.99  # a point, every cycle but a few stops
    assert s["speed"]["physics"]["within"] >= 0.8  # to 0.01 m: player_rand scatters the rest
    assert s["speed"]["physics"]["p90"] < s["speed"]["hold"]["p90"] / 3
    assert s["head_angle"]["physics"]["within"] >= 0.98
    turns = summary(errors, ("turn",))
    assert turns["body"]["physics"]["median"] < turns["body"]["hold"]["median"] / 10
    assert s["position"]["physics"]["median"] < s["position"]["hold"]["median"]
    assert np.all(np.isin(errors.action, ["dash", "turn", "kick", "none", "move", "catch", "tackle"]))


def test_the_game_setup_gives_the_observers_player_type(data_dir):
    from fakeserver.bridge.importer import import_trace

    episode, _ = import_trace(data_dir / "helios_base_l_7.jsonl.gz")
    import json

    game = json.loads(episode.game)
    p = BodyParams.from_game(game, episode.unum)
    assert p.ball_decay == pytest.approx(float(game["server_params"]["ball_decay"]))
    # helios-base 7 was changed to type 6 (its last change_player_type that names one)
    own = [t for u, t in game["change_player_types"] if u == episode.unum and t is not None][-1]
    t = next(t for t in game["player_types"] if int(t["id"]) == int(own))
    assert own != 0 and p.dash_power_rate == pytest.approx(float(t["dash_power_rate"]))
    assert p.player_speed_max == pytest.approx(float(t["player_speed_max"]))
    assert BodyParams.from_game(None).dash_power_rate == 0.006
