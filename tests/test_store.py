"""The case-base store (Arrow IPC and Parquet): lossless round trips, the index columns
against the plain reference, refusals in one line, appends, lazy opening, and a query."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import attrs
import numpy as np
import pyarrow as pa
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fakeserver.bridge.importer import import_trace
from sequences.cases.case import Case, CaseBase, Episode, write_casebase
from sequences.cases.problem import ACTION_ARITY, Action
from sequences.cases.scene import COUNTERS, BodySense, Heard, Scene, SeenObject
from sequences.cases.textfiles import SequenceFileError
from sequences.store.arrow import (
    StoredCases,
    append_store,
    drop_parts,
    open_store,
    parts_dir,
    write_store,
)
from sequences.store.opening import load_casebase, save_casebase
from sequences.store.search import CaseIndex, _features, scene_arrays
from sequences.store.slots import ALL_TYPES

from paths import DATA

# ------------------------------------------------------------------------------ strategies

finite = st.floats(-1e6, 1e6, allow_nan=False)
opt = st.none() | finite
ids = st.sampled_from(
    ["ball", "ball ?", "flag c", "flag r t", "flag p l c", "flag t r 10", "flag ?", "goal l", "goal r",
     "goal ?", "line l", "line b", "player", "player A", "player A 3", "player B 1 goalie", "player ?"]
)


@st.composite
def seen(draw):
    from sequences.cases.scene_json import id_fields

    ident = id_fields(draw(ids))
    chg = draw(st.booleans())
    return SeenObject(
        *ident,
        draw(st.none() | st.floats(0, 120)),
        draw(st.floats(-180, 180)),
        draw(finite) if chg else None,
        draw(finite) if chg else None,
        draw(opt), draw(opt), draw(opt),
        draw(st.sampled_from([None, "t", "k"])),
    )


@st.composite
def bodies(draw):
    maybe = lambda s: draw(st.none() | s)  # noqa: E731
    return BodySense(
        view_quality=draw(st.sampled_from(["high", "low"])),
        view_width=draw(st.sampled_from(["narrow", "normal", "wide"])),
        stamina=draw(finite), effort=draw(finite), capacity=draw(opt), speed=draw(finite),
        speed_dir=draw(opt), head_angle=draw(opt),
        counters=tuple(sorted(draw(st.dictionaries(st.sampled_from(COUNTERS), st.integers(0, 10**6))).items())),
        arm=maybe(st.tuples(st.integers(0, 9), st.integers(0, 9), finite, finite, st.integers(0, 99))),
        focus_target=maybe(st.tuples(st.sampled_from(["l", "r"]), st.integers(1, 11))),
        focus_count=maybe(st.integers(0, 99)),
        tackle=maybe(st.tuples(st.integers(0, 9), st.integers(0, 99))),
        collision=maybe(st.lists(st.sampled_from(["ball", "player", "post"]), max_size=3).map(tuple)),
        foul=maybe(st.tuples(st.integers(0, 9), st.sampled_from(["none", "yellow", "red"]))),
        focus_point=maybe(st.tuples(finite, finite)),
    )


hears = st.builds(
    Heard,
    st.sampled_from(["referee", "self", "player", "online_coach_left"]),
    st.none() | st.text(max_size=12),
    st.none() | st.floats(-180, 180),
    st.none() | st.sampled_from(["our", "opp"]),
    st.none() | st.integers(1, 11),
    st.none() | st.floats(-999, 999),
)


@st.composite
def actions(draw):
    name = draw(st.sampled_from(sorted(ACTION_ARITY)))
    n = draw(st.sampled_from(ACTION_ARITY[name]))
    args = tuple(draw(st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=n, max_size=n)))
    others = tuple(draw(st.lists(st.tuples(st.sampled_from(["turn_neck", "say", "change_view"]),
                                            st.lists(st.text(max_size=6), max_size=2).map(tuple)), max_size=2)))
    return Action(name, args, others)


@st.composite
def casebases(draw):
    episodes = []
    for k in range(draw(st.integers(1, 3))):
        eid = f"ep{k}"
        cases = []
        for i in range(draw(st.integers(0, 5))):
            objs = draw(st.none() | st.lists(seen(), max_size=8).map(tuple))
            cases.append(Case(
                Scene(objs, draw(bodies()), tuple(draw(st.lists(hears, max_size=3)))),
                draw(actions()), draw(st.integers(0, 6000)), eid, i,
                draw(st.sampled_from(["play_on", "kick_off_l", "goal_r"])),
                see_offset_ms=draw(st.none() | st.floats(0, 999)),
                clock_stopped=draw(st.booleans()),
                cycle_ms=draw(st.none() | st.floats(1, 10000)),
                since_init_ms=draw(st.none() | st.floats(0, 1e7)),
                answer_offset_ms=draw(st.none() | st.floats(0, 10000)),
                source=draw(st.none() | st.text(max_size=10)),
            ))
        game = draw(st.none() | st.just(json.dumps({"server_params": {"x": 1}}, sort_keys=True)))
        episodes.append(Episode(eid, tuple(cases), draw(st.none() | st.sampled_from(["A", "B"])),
                                draw(st.none() | st.sampled_from("lr")), draw(st.none() | st.integers(1, 11)),
                                draw(st.none() | st.integers(1, 19)), draw(st.none() | st.text(max_size=8)), game))
    return CaseBase(tuple(episodes))


def _lines(path) -> list:
    return [json.loads(line) for line in path.read_text().splitlines()]


@given(casebases(), st.sampled_from([".arrow", ".parquet"]))
@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_json_to_store_to_json_loses_nothing(tmp_path_factory, cb, suffix):
    """Every field, the timing fields, ``source``, non-finite arguments, the episodes' setup."""
    d = tmp_path_factory.mktemp("rt")
    first, store, back = d / "a.jsonl", d / f"b{suffix}", d / "c.jsonl"
    write_casebase(first, cb)
    save_casebase(store, load_casebase(first, cache=False))
    save_casebase(back, load_casebase(store))
    assert _lines(back) == _lines(first)
    got = load_casebase(store)
    assert [e.id for e in got.episodes] == [e.id for e in cb.episodes]
    for a, b in zip(got.episodes, cb.episodes, strict=True):
        assert (a.team, a.side, a.unum, a.version, a.source, a.game) == (b.team, b.side, b.unum, b.version, b.source, b.game)
        for x, y in zip(a.cases, b.cases, strict=True):
            same_args = all(u == v or (math.isnan(u) and math.isnan(v)) for u, v in zip(x.action.args, y.action.args, strict=True))
            assert same_args and attrs.evolve(x, action=y.action) == y


# ------------------------------------------------------------------------------ the shared games


@pytest.fixture(scope="module")
def games():
    eps = [import_trace(DATA / f)[0] for f in ("helios_base_l_7.lsf.gz", "krislet_small_1.lsf")]
    return CaseBase(tuple(eps))


@pytest.fixture(scope="module")
def stored(games, tmp_path_factory):
    path = tmp_path_factory.mktemp("store") / "games.arrow"
    write_store(path, games)
    return path


def test_a_store_opens_lazily_and_gives_the_same_cases(games, stored):
    cb = load_casebase(stored)
    assert all(isinstance(e.cases, StoredCases) for e in cb.episodes)
    store = cb.episodes[0].cases.store
    assert store._made == {}  # no case made by opening
    assert cb == games
    assert cb.action_counts() == games.action_counts()
    assert cb.field_counts("body.view_width") == games.field_counts("body.view_width")
    e = cb.episodes[0]
    assert e.cases[100:103] == games.episodes[0].cases[100:103]
    assert e.predecessors(5, 3) == games.episodes[0].predecessors(5, 3)


def test_index_columns_equal_the_plain_reference(games, stored):
    """The vectorised prefilter points and counts equal the per-scene code's."""
    store = open_store(stored)
    feats = store.column("index_features").combine_chunks().values.to_numpy().reshape(-1, 14)
    counts = store.column("index_counts").combine_chunks().values.to_numpy().reshape(-1, 7)
    row = 0
    for e in games.episodes:
        for c in e.cases:
            sa = scene_arrays(c.scene, e.team)
            np.testing.assert_allclose(feats[row], _features(sa), atol=1e-9)
            assert counts[row].tolist() == [len(sa.residual.get(t, ())) for t in ALL_TYPES]
            row += 1


@given(st.lists(st.lists(seen(), max_size=10), min_size=1, max_size=6), st.sampled_from([None, "A", "B"]))
@settings(max_examples=100, deadline=None)
def test_index_columns_equal_the_reference_on_any_scene(scenes, team):
    from sequences.store.schema import cases_table

    cases = [Case(Scene(tuple(objs)), Action(), 0, "e", i) for i, objs in enumerate(scenes)]
    t = cases_table(cases, [team] * len(cases))
    feats = t.column("index_features").combine_chunks().values.to_numpy().reshape(-1, 14)
    counts = t.column("index_counts").combine_chunks().values.to_numpy().reshape(-1, 7)
    for i, c in enumerate(cases):
        sa = scene_arrays(c.scene, team)
        np.testing.assert_allclose(feats[i], _features(sa), atol=1e-9)
        assert counts[i].tolist() == [len(sa.residual.get(t, ())) for t in ALL_TYPES]


def test_the_search_over_a_store_equals_the_search_over_objects(games, stored):
    mem, mapped = CaseIndex(games), CaseIndex(load_casebase(stored))
    rng = np.random.default_rng(3)
    for i in rng.choice(len(mem), size=40, replace=False):
        i = int(i)
        scene, team = mem.cases[i].scene, mem.teams[i]
        assert mapped.teams[i] == team
        a = mem.nearest(scene, team, k=3, exclude={i})
        b = mapped.nearest(scene, team, k=3, exclude={i})
        assert [(m.position, m.similarity) for m in a] == [(m.position, m.similarity) for m in b]
        ref = mapped.brute_force(scene, team, k=3, exclude={i})
        assert [m.similarity for m in mapped.exact_nearest(scene, team, k=3, exclude={i})] == pytest.approx(
            [m.similarity for m in ref], abs=1e-12
        )


def test_a_split_of_a_store_is_searched_from_its_rows(games, stored):
    from sequences.active.imitation import split_by_time

    train, test = split_by_time(load_casebase(stored), 0.5)
    mem_train, _ = split_by_time(games, 0.5)
    index = CaseIndex(train)
    assert len(index) == len(mem_train)
    assert isinstance(index.cases[0], Case) and index.cases[len(index) - 1] == CaseIndex(mem_train).cases[-1]
    q = test.episodes[0].cases[10]
    assert index.nearest(q.scene, "HELIOS_base")[0].similarity == pytest.approx(
        CaseIndex(mem_train).nearest(q.scene, "HELIOS_base")[0].similarity, abs=1e-12
    )


# ------------------------------------------------------------------------------ refusals, appends


def _one_line_error(path) -> str:
    with pytest.raises(SequenceFileError) as exc:
        load_casebase(path)
    text = str(exc.value)
    assert "\n" not in text and str(path) in text
    return text


def test_a_damaged_or_foreign_store_is_refused_in_one_line(stored, tmp_path):
    data = stored.read_bytes()
    cut = tmp_path / "cut.arrow"
    cut.write_bytes(data[: len(data) // 2])
    assert "cut short or damaged" in _one_line_error(cut)
    plain = tmp_path / "plain.arrow"
    x = pa.table({"x": pa.array([1, 2], pa.int32())})
    with pa.ipc.new_file(plain, x.schema) as w:
        w.write_table(x)
    assert "not a case-base store" in _one_line_error(plain)
    t = open_store(stored).table()
    meta = json.loads(t.schema.metadata[b"rcss-fakeserver"])
    for change, said in (({"format_version": 99}, "format version 99"), ({"format": "x"}, "format 'x'")):
        other = tmp_path / "other.arrow"
        write_store(other, t.replace_schema_metadata({b"rcss-fakeserver": json.dumps({**meta, **change}).encode()}))
        assert said in _one_line_error(other)
    fewer = tmp_path / "fewer.arrow"
    write_store(fewer, t.slice(0, 100).replace_schema_metadata(t.schema.metadata))
    assert "it holds 100 rows" in _one_line_error(fewer)


def test_appending_adds_a_part_and_never_writes_the_store_again(games, stored, tmp_path):
    path = tmp_path / "grow.arrow"
    path.write_bytes(stored.read_bytes())
    before = path.stat().st_mtime_ns, path.read_bytes()
    krislet = games.episodes[1]
    added = attrs.evolve(krislet, id="answers-1", cases=tuple(attrs.evolve(c, episode="answers-1") for c in krislet.cases[:30]))
    append_store(path, [added])
    assert (path.stat().st_mtime_ns, path.read_bytes()) == before
    cb = load_casebase(path)
    assert [e.id for e in cb.episodes] == [e.id for e in games.episodes] + ["answers-1"]
    assert cb.episodes[-1] == added
    assert CaseIndex(cb).nearest(added.cases[3].scene, added.team)[0].similarity == pytest.approx(1.0)
    with pytest.raises(SequenceFileError, match="in the store already"):
        append_store(path, [added])
    # a split of a store of two files: its rows gathered from both
    from sequences.active.imitation import split_by_time

    train, _ = split_by_time(cb, 0.5)
    mem_train, _ = split_by_time(CaseBase((*games.episodes, added)), 0.5)
    a, b = CaseIndex(train), CaseIndex(mem_train)
    for i in (0, 5, len(a) - 1):
        q = b.cases[i]
        assert [(m.position, m.similarity) for m in a.nearest(q.scene, b.teams[i], k=2, exclude={i})] == [
            (m.position, m.similarity) for m in b.nearest(q.scene, b.teams[i], k=2, exclude={i})]
    # the store as it was before the append, and a redone append
    assert len(open_store(path, parts=0)) == len(games)
    drop_parts(path, 0)
    assert len(load_casebase(path)) == len(games)
    append_store(path, [added])
    assert load_casebase(path).episodes[-1] == added
    # convert makes one file of it all, and the parts go
    one = tmp_path / "one.arrow"
    save_casebase(one, cb)
    assert not parts_dir(one).exists() and load_casebase(one) == cb


# ------------------------------------------------------------------------------ the CLI, a query


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "fakeserver", *map(str, args)], cwd=cwd, capture_output=True, text=True, timeout=300)


def test_import_convert_info_and_commands_take_either_form(tmp_path):
    trace = DATA / "krislet_small_1.lsf"
    r = _cli("import", trace, "-o", tmp_path / "k.arrow", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    r = _cli("import", trace, "-o", tmp_path / "k.jsonl", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    for a, b in (("k.arrow", "k2.jsonl"), ("k.jsonl", "k.parquet"), ("k.parquet", "k3.arrow")):
        r = _cli("casebase", "convert", tmp_path / a, tmp_path / b, cwd=tmp_path)
        assert r.returncode == 0 and "260 cases" in r.stdout, r.stderr
    assert _lines(tmp_path / "k2.jsonl") == _lines(tmp_path / "k.jsonl")
    r = _cli("casebase", "info", tmp_path / "k3.arrow", "--json", cwd=tmp_path)
    info = json.loads(r.stdout)
    assert (info["episodes"], info["cases"], info["actions"]["dash"]) == (1, 260, 89)
    for form in ("k.arrow", "k.jsonl"):
        r = _cli("imitate", "--offline", "--case-base", tmp_path / form, "--split", "0.5", "--json", tmp_path / f"{form}.json", cwd=tmp_path)
        assert r.returncode == 0, r.stderr
    reports = [json.loads((tmp_path / f"{f}.json").read_text()) for f in ("k.arrow", "k.jsonl")]
    for r in reports:
        r.pop("seconds")
    assert reports[0] == reports[1] and reports[0]["cases"] > 100
    r = _cli("casebase", "info", tmp_path / "k.jsonl.json", cwd=tmp_path)
    assert r.returncode == 1 and len(r.stderr.strip().splitlines()) == 1


def test_a_duckdb_query_over_a_store(games, stored):
    """The query of docs/casebase.md: kicks made with the ball seen nearer than 1 m."""
    duckdb = pytest.importorskip("duckdb")
    cases = open_store(stored).table()  # noqa: F841 - DuckDB reads the local by its name
    got = duckdb.sql(
        "select count(*) from cases, unnest(cases.see) as u(o) "
        "where cases.action.name = 'kick' and o.id = 'ball' and o.dist < 1.0"
    ).fetchall()[0][0]
    want = sum(
        1 for e in games.episodes for c in e.cases if c.action.name == "kick"
        for o in (c.scene.objects or ()) if o.kind == "ball" and not o.close and o.dist is not None and o.dist < 1.0
    )
    assert got == want and want > 0


def test_designs_read_a_stored_episode_without_making_its_cases(games, stored, tmp_path):
    """An experiment over a big store starts at once: the game's end is found from the
    play-mode column, and the campaign's fingerprint from the first and last cases."""
    from fakeserver.commands.campaign import _fingerprint
    from sequences.experiments.designs import _played

    cb = load_casebase(stored)
    e = cb.episodes[0]
    assert isinstance(_played(e.cases), StoredCases) and len(_played(e.cases)) == len(_played(games.episodes[0].cases))
    assert _fingerprint(cb) == _fingerprint(games)
    from sequences.store.arrow import _BLOCK

    assert set(e.cases.store._made) <= {(0, 0), (0, (len(cb) - 1) // _BLOCK)}  # the first and last cases' blocks
    assert tuple(_played(e.cases)) == _played(games.episodes[0].cases)
    ended = CaseBase((attrs.evolve(games.episodes[1], cases=tuple(
        attrs.evolve(c, play_mode="time_over") if c.index >= 200 else c for c in games.episodes[1].cases)),))
    path = tmp_path / "ended.arrow"
    write_store(path, ended)
    assert len(_played(load_casebase(path).episodes[0].cases)) == len(_played(ended.episodes[0].cases)) == 200
