"""Faults: a full disk, an I/O error, a read-only file system or a file removed under a
writer never loses a record taken in and never leaves a broken line or a half-written
output. The faults are injected (:class:`sequences.cases.storage.FaultyFiles`), so CI runs them
without special file systems. Every loop is bounded in count and time."""

from __future__ import annotations

import errno
import json
import os

import pytest
import trio
from hypothesis import given, settings
from hypothesis import strategies as st

from fakeserver.daemon.control import handle_request
from fakeserver.daemon.daemon import FakeServer, ServeConfig
from fakeserver.daemon.status import status_of
from sequences.cases.caselog import CaseLogWriter, read_caselog
from sequences.cases.seqfile import sequence_to_lines
from sequences.cases.storage import (
    AppendLog,
    FaultyFiles,
    OutputError,
    atomic_output,
    files_for,
    parse_faults,
    write_output,
)

from helpers import ScriptedAgent, numbered_sequence

HEADER = b'{"kind":"test"}\n'


def _lines(path) -> list[bytes]:
    data = path.read_bytes()
    return [x + b"\n" for x in data.split(b"\n")[:-1]] + ([data.rsplit(b"\n", 1)[-1]] if not data.endswith(b"\n") else [])


# -- the append log ------------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(
    lines=st.lists(st.binary(min_size=0, max_size=40).map(lambda b: b.replace(b"\n", b"") + b"\n"),
                   min_size=1, max_size=30),
    budgets=st.lists(st.integers(min_value=0, max_value=120), min_size=1, max_size=4),
    code=st.sampled_from([errno.ENOSPC, errno.EIO, errno.EROFS]),
)
def test_append_log_keeps_every_line_through_faults(tmp_path_factory, lines, budgets, code):
    """Whatever the disk takes before it fails, and however often: the file only ever holds
    whole lines, a prefix of what was taken in; once the disk takes writes again, all of
    them, in order, each once."""
    path = tmp_path_factory.mktemp("log") / "log.jsonl"
    files = FaultyFiles(code, after=10**9)
    files.heal()
    log = AppendLog(path, files, HEADER)
    taken = [HEADER]
    chunks = [lines[i::len(budgets)] for i in range(len(budgets))]
    for budget, chunk in zip(budgets, chunks, strict=True):
        files.fail(code, after=budget)
        for line in chunk:
            log.append(line)
            taken.append(line)
            log.flush()
            on_file = _lines(path)
            assert on_file == taken[: len(on_file)]  # whole lines, in order, nothing else
            assert all(x.endswith(b"\n") for x in on_file)
        assert log.waiting == len(taken) - len(_lines(path))
        if log.waiting:
            assert log.fault is not None and log.fault.errno == code
    files.heal()
    assert log.flush()
    assert log.fault is None and log.waiting == 0
    assert _lines(path) == taken
    assert log.close() == 0


def test_append_log_remade_when_removed_under_it(tmp_path):
    path = tmp_path / "log.jsonl"
    log = AppendLog(path, None, HEADER)
    log.append(b"one\n")
    assert log.flush()
    path.unlink()  # a careless clean-up while the daemon writes
    log.append(b"two\n")
    assert log.flush()
    assert path.read_bytes() == HEADER + b"one\ntwo\n"
    log.close()


def test_append_log_opened_on_a_broken_last_line_cuts_it(tmp_path):
    """A file a killed writer left with a piece of a line: appending resumes after the last
    whole line, not glued to the piece."""
    path = tmp_path / "log.jsonl"
    path.write_bytes(HEADER + b'{"a":1}\n{"b":')
    log = AppendLog(path, None, HEADER)
    log.append(b'{"c":3}\n')
    assert log.flush()
    assert path.read_bytes() == HEADER + b'{"a":1}\n{"c":3}\n'
    log.close()


def test_case_log_on_a_read_only_file_system_names_the_file(tmp_path):
    with pytest.raises(OutputError) as err:
        CaseLogWriter(tmp_path / "cases.jsonl", FaultyFiles(errno.EROFS, at_open=True))
    assert str(err.value) == f"cannot write {tmp_path / 'cases.jsonl'}: read-only file system"


def test_case_log_counts_cases_and_ends_apart(tmp_path):
    from sequences.cases.caselog import ClientRef, SequenceEndRecord

    w = CaseLogWriter(tmp_path / "cases.jsonl")
    w.write_end(SequenceEndRecord("s", 1, False, 0, 3, ClientRef("T", 1, "l", 19), "gone"))
    assert (w.cases, w.ends, w.records) == (0, 1, 1)
    assert w.close() == 0


# -- outputs -------------------------------------------------------------------------------


@pytest.mark.parametrize("code", [errno.ENOSPC, errno.EIO, errno.EROFS])
@pytest.mark.parametrize("after", [0, 5, 70_000])
def test_an_output_is_whole_or_the_old_one(tmp_path, code, after):
    path = tmp_path / "out.jsonl"
    path.write_text("old\n")
    with pytest.raises(OutputError) as err, atomic_output(
        path, files=FaultyFiles(code, after=after)
    ) as fh:
        for i in range(20_000):
            fh.write(f"line {i}\n")
    assert str(err.value).startswith(f"cannot write {path}: ")
    assert str(err.value).endswith(os.strerror(code).lower())
    assert path.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.jsonl"]  # no temporary left


def test_writers_of_one_output_with_one_pid_do_not_share_a_temporary(tmp_path):
    """Pods of a Job write the same cache on a shared volume, each as pid 1 of its container:
    two writers at once (here one process, so one pid) each leave the output whole."""
    path = tmp_path / "cache.arrow"
    with atomic_output(path, "wb") as a, atomic_output(path, "wb") as b:
        for i in range(10_000):
            a.write(b"a%05d\n" % i)
            b.write(b"b%05d\n" % i)
    assert path.read_bytes() == b"".join(b"a%05d\n" % i for i in range(10_000))  # a renamed last
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cache.arrow"]


def test_an_output_into_a_missing_folder_or_onto_a_folder(tmp_path):
    with pytest.raises(OutputError, match="no such file or directory"):
        write_output(tmp_path / "missing" / "x.json", "{}")
    with pytest.raises(OutputError, match="is a directory"):
        write_output(tmp_path, "{}")
    write_output(tmp_path / "x.json", "{}\n")
    assert (tmp_path / "x.json").read_text() == "{}\n"


def test_faults_from_the_environment(monkeypatch, tmp_path):
    assert parse_faults("ENOSPC:after=10:match=*.png;EIO") == (
        parse_faults("enospc:after=10:match=*.png")[0],
        parse_faults("EIO")[0],
    )
    with pytest.raises(ValueError, match="ENOPE"):
        parse_faults("ENOPE")
    with pytest.raises(ValueError, match="after=x"):
        parse_faults("EIO:after=x")
    monkeypatch.setenv("FAKESERVER_FAULTS", "EIO:after=3:match=*.png")
    assert isinstance(files_for(tmp_path / "a.png"), FaultyFiles)
    assert not isinstance(files_for(tmp_path / "a.json"), FaultyFiles)
    with pytest.raises(OutputError, match="input/output error"):
        write_output(tmp_path / "a.png", b"12345")
    assert not (tmp_path / "a.png").exists()


# -- the daemon ----------------------------------------------------------------------------


@pytest.mark.parametrize("clock", ["synch", "realtime"])
async def test_a_full_disk_holds_presentation_and_loses_no_answer(tmp_path, clock):
    """The disk fills a few records in: the daemon keeps running, both experts keep their
    connection, presentation stands while status says why; space comes back and it goes on
    by itself, with every answer on file, once, in order."""
    files = FaultyFiles(errno.ENOSPC, after=6_000)  # the header and a few records
    path = tmp_path / "cases.jsonl"
    config = ServeConfig(port=0, clock=clock, time_scale=5.0, case_log=str(path),
                         files=files, caselog_retry_s=0.05)
    server = FakeServer(config)
    n = 40
    async with trio.open_nursery() as nursery:
        port = await nursery.start(server.serve)
        agents = [ScriptedAgent(port, team="Stub") for _ in range(2)]
        for a in agents:
            await a.connect()
        for k in (1, 2):  # fed as the control socket's feed does
            reply = await handle_request(
                server, {"op": "feed", "sequence": list(sequence_to_lines(numbered_sequence(n, f"s{k}")))}
            )
            assert reply["ok"], reply
        for a in agents:
            nursery.start_soon(a.run, 60.0)
        with trio.fail_after(30):
            while not server.records.held:
                await trio.sleep(0.01)
        st = status_of(server)
        assert st["held"] and st["case_log"]["fault"] == "no space left on device"
        assert st["case_log"]["message"].startswith("case log: no space left on device, ")
        assert st["case_log"]["waiting"] > 0
        cycle = server.core.view().cycle
        await trio.sleep(0.5)
        assert server.core.view().cycle == cycle  # held: no problem shown whose answer cannot be kept
        assert all(c["state"] != "gone" for c in status_of(server)["clients"])
        files.heal()
        with trio.fail_after(60):
            done = await server.wait(timeout=60)
        assert done["ok"], done
        assert [f["state"] for f in done["feeds"]] == ["done", "done"]
        assert not server.records.held and server.records.writer.waiting == 0
        nursery.cancel_scope.cancel()
    for a in agents:
        a.close()
    assert server.records.lost == 0
    log = read_caselog(path)
    assert not log.errors
    steps = sorted((c.sequence, c.step) for c in log.cases)
    assert steps == sorted((f"s{k}", i) for k in (1, 2) for i in range(n))
    assert sorted(e.sequence for e in log.ends) == ["s1", "s2"] and all(e.complete for e in log.ends)
    for line in path.read_text().splitlines():
        json.loads(line)  # every line whole


async def test_records_that_cannot_be_written_at_shutdown_are_counted(tmp_path):
    files = FaultyFiles(errno.EIO, after=4_000)
    path = tmp_path / "cases.jsonl"
    server = FakeServer(ServeConfig(port=0, clock="synch", case_log=str(path), files=files,
                                    caselog_retry_s=0.05))
    async with trio.open_nursery() as nursery:
        port = await nursery.start(server.serve)
        agent = ScriptedAgent(port)
        await agent.connect()
        await handle_request(server, {"op": "feed", "sequence": list(sequence_to_lines(numbered_sequence(30)))})
        nursery.start_soon(agent.run, 30.0)
        with trio.fail_after(30):
            while not server.records.held:
                await trio.sleep(0.01)
        nursery.cancel_scope.cancel()
    agent.close()
    log = read_caselog(path)
    on_file = len(log.cases) + len(log.ends)
    assert server.records.lost > 0
    # taken in = on file + lost: nothing reported as written that is not
    assert on_file + server.records.lost == server.records.writer.records
    assert not log.errors


# -- a campaign on a full disk -------------------------------------------------------------


def _report_figures(folder):
    """What a campaign's report says, less when it ran (wall times)."""
    data = json.loads((folder / "report.json").read_text())
    return data["scores"]


@pytest.mark.slow
@pytest.mark.parametrize("fails", ["sequences.jsonl", "report.md", "*.png"])
def test_a_campaign_on_a_full_disk_fails_in_one_line_and_resumes_whole(
    fails, tmp_path, capsys, monkeypatch
):
    """The disk is full where the campaign writes its design, its report or its plots: one
    line, a non-zero exit, no half-written file; with space back, --resume completes it
    with the report an uninterrupted campaign gives."""
    from expert_adapters.simulation import observed_case_base
    from fakeserver.commands.cli import main
    from sequences.cases.case import write_casebase

    write_casebase(tmp_path / "cb.jsonl", observed_case_base("reactive", episodes=1, cycles=200, seed=3))
    common = ["experiment", "connecting", "--case-base", str(tmp_path / "cb.jsonl"), "--expert",
              "stub-reactive", "--runs", "2", "--per-run", "6", "--seed", "5"]
    assert main([*common, "-o", str(tmp_path / "whole")]) == 0
    camp = tmp_path / "camp"
    monkeypatch.setenv("FAKESERVER_FAULTS", f"ENOSPC:after=64:match={fails}")
    capsys.readouterr()
    assert main([*common, "-o", str(camp)]) == 1
    err = [x for x in capsys.readouterr().err.splitlines() if x.strip()]
    assert len(err) == 1 and "cannot write" in err[0] and "no space left on device" in err[0], err
    assert not list(camp.rglob(".*.tmp-*"))  # no temporary left
    if fails == "sequences.jsonl":
        assert not (camp / "sequences.jsonl").exists()
    else:
        assert not (camp / "report.md").exists() or fails != "report.md"
    monkeypatch.delenv("FAKESERVER_FAULTS")
    assert main([*common, "--resume", "-o", str(camp)]) == 0
    assert _report_figures(camp) == _report_figures(tmp_path / "whole")
    assert (camp / "report.md").read_text().count("\n") > 10
