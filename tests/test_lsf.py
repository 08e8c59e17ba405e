"""Case bases written as ``.lsf`` traces (``fakeserver casebase convert CB out.lsf``) and read
back by ``fakeserver import`` to the same cases: the recorded traces of three lineages
(protocol 9 Krislet and Trilearn, protocol 18 helios-base in synch-see), and a timed
recording, whose arrival times an ``.lsf`` has no place for."""

from __future__ import annotations

import subprocess
import sys

import attrs
import pytest

from fakeserver.bridge.importer import import_trace
from fakeserver.bridge.lsf import lsf_paths, write_lsf
from sequences.cases.case import CaseBase, read_casebase, write_casebase

from paths import DATA

#: what a case is, besides which episode and file it came from
_FIELDS = [f.name for f in attrs.fields(type(import_trace(DATA / "krislet_small_1.lsf")[0].cases[0]))]


def _round_trip(tmp_path, name):
    e, _ = import_trace(DATA / name)
    out = tmp_path / "out.lsf"
    assert write_lsf(out, CaseBase((e,))) == [out]
    back, report = import_trace(out, e.id)
    assert report.errors == ()
    return e, back


@pytest.mark.parametrize(
    "name", ["krislet_small_1.lsf", "trilearn_l_7.lsf.gz", "helios_base_l_7.lsf.gz"]
)
def test_an_lsf_written_from_an_lsf_reads_back_to_the_same_cases(tmp_path, name):
    e, back = _round_trip(tmp_path, name)
    assert (back.team, back.side, back.unum, back.version) == (e.team, e.side, e.unum, e.version)
    assert len(back.cases) == len(e.cases) > 200
    for a, b in zip(e.cases, back.cases, strict=True):
        for field in _FIELDS:
            assert getattr(a, field) == getattr(b, field), (name, a.index, field)
    # the kicks and tackles of the players seen, as recorded (Trilearn's v9 and helios's far
    # players carry them)
    flags = sum(o.action is not None for c in back.cases for o in c.scene.objects or ())
    assert flags == sum(o.action is not None for c in e.cases for o in c.scene.objects or ())


def test_a_timed_recording_keeps_all_but_its_arrival_times(tmp_path):
    e, back = _round_trip(tmp_path, "helios_base_l_7.jsonl.gz")
    assert len(back.cases) == len(e.cases)

    def hears(c):
        return [(h.sender, h.message, h.direction, h.team, h.unum) for h in c.scene.heard]

    for a, b in zip(e.cases, back.cases, strict=True):
        assert (a.scene.objects, a.scene.body, hears(a)) == (b.scene.objects, b.scene.body, hears(b)), a.index
        assert (a.action, a.time, a.play_mode, a.clock_stopped) == (b.action, b.time, b.play_mode, b.clock_stopped)
    assert any(c.cycle_ms is not None for c in e.cases) and all(c.cycle_ms is None for c in back.cases)


def test_convert_writes_an_lsf_an_episode_that_import_reads(tmp_path):
    e1, _ = import_trace(DATA / "krislet_small_1.lsf")
    e2 = attrs.evolve(e1, id="second", cases=tuple(attrs.evolve(c, episode="second") for c in e1.cases[:40]))
    cb = tmp_path / "cb.jsonl"
    write_casebase(cb, CaseBase((e1, e2)))
    target = tmp_path / "out.lsf"
    got = subprocess.run(
        [sys.executable, "-m", "fakeserver", "casebase", "convert", str(cb), str(target)],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert got.returncode == 0, got.stderr
    files = [tmp_path / "out.krislet_small_1.lsf", tmp_path / "out.second.lsf"]
    assert [p for p, _ in lsf_paths(target, CaseBase((e1, e2)))] == files
    assert all(p.exists() for p in files) and not target.exists()
    imported = tmp_path / "back.jsonl"
    done = subprocess.run(
        [sys.executable, "-m", "fakeserver", "import", *map(str, files), "-o", str(imported)],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    back = read_casebase(imported)
    assert [len(e.cases) for e in back.episodes] == [len(e1.cases), 40]
    assert [c.action for c in back.episodes[1].cases] == [c.action for c in e2.cases]


def test_an_lsf_that_cannot_be_written_is_one_clear_line(tmp_path):
    cb = tmp_path / "cb.jsonl"
    write_casebase(cb, CaseBase((import_trace(DATA / "krislet_small_1.lsf")[0],)))
    got = subprocess.run(
        [sys.executable, "-m", "fakeserver", "casebase", "convert", str(cb), str(tmp_path / "no" / "x.lsf")],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert got.returncode == 1
    assert got.stderr.strip() == f"fakeserver casebase: cannot write {tmp_path / 'no' / 'x.lsf'}: no such file or directory"


@pytest.mark.parametrize("name", ["helios_base_l_7.jsonl.gz", "orca_l_7.jsonl.gz", "trilearn_l_7.jsonl.gz"])
def test_every_recorded_see_is_rendered_back_byte_for_byte(name):
    """What the daemon shows an expert of a recorded see is what rcssserver 19 sent: every
    see of the recording, rendered for the recording's protocol version (18, 7, 9) from the
    imported objects, equals the recorded text (the players' kick and tackle flags as
    rcssserver gives them to that version, far players too)."""
    import gzip
    import json

    from fakeserver.bridge.render import see_tail

    e, _ = import_trace(DATA / name)
    recorded = {}
    with gzip.open(DATA / name, "rt") as fh:
        for line in fh:
            rec = json.loads(line)
            if rec.get("dir") == "s2c" and rec["raw"].startswith("(see "):
                text = rec["raw"].rstrip("\0")
                recorded.setdefault(int(text.split()[1]), text)
    checked = 0
    for c in e.cases:
        if c.scene.objects is None or c.clock_stopped or c.time not in recorded:
            continue
        assert f"(see {c.time}{see_tail(c.scene.objects, e.version)}" == recorded[c.time], c.index
        checked += 1
    assert checked > 1500
