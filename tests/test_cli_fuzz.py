"""Every subcommand against the inputs a careless user gives it: a missing path, a folder, an
empty file, a truncated gzip, binary garbage, a file with one bad line, an output that cannot
be written (a missing folder, a folder, a full disk) and a busy port. Each must exit non-zero
with one line on stderr naming the file (and the line, where there is one), no traceback, and
leave no half-written output behind.

The commands run in this process (``fakeserver.commands.cli.main``), so that an uncaught
exception fails the test with its traceback; the faults of a full disk are injected through
``FAKESERVER_FAULTS`` (:mod:`sequences.cases.storage`)."""

from __future__ import annotations

import gzip
import json
import socket

import pytest

from fakeserver.commands.cli import main as cli_main
from fakeserver.commands.run import free_port
from sequences.cases.caselog import CaseLogWriter, CaseRecord, ClientRef
from sequences.cases.seqfile import write_sequences

from helpers import numbered_sequence

BAD_INPUTS = ("missing", "folder", "empty", "truncated-gzip", "garbage", "bad-line")


@pytest.fixture(scope="module")
def good(tmp_path_factory, data_dir):
    """A small case base (a Krislet trace imported), a sequence file and a case log."""
    d = tmp_path_factory.mktemp("good")
    cb = d / "cb.jsonl"
    assert cli_main(["import", str(data_dir / "krislet_small_1.lsf"), "-o", str(cb)]) == 0
    seq = d / "seq.jsonl"
    write_sequences(seq, [numbered_sequence(6, "s1")])
    log = d / "cases.jsonl"
    w = CaseLogWriter(log)
    client = ClientRef("Stub", 1, "l", 19)
    for i, p in enumerate(numbered_sequence(6, "s1").problems):
        w.write_case(CaseRecord("s1", 1, i, "target", i + 1, p.time, client, p, p.answer, True,
                                answer=p.answer))
    assert w.close() == 0
    store = d / "cb.arrow"
    assert cli_main(["casebase", "convert", str(cb), str(store)]) == 0
    return {"cb": cb, "seq": seq, "log": log, "dir": d, "store": store}


def _bad_input(kind: str, like, folder):
    """A bad input of ``kind`` made from the good file ``like`` (its name kept)."""
    path = folder / f"bad-{kind}-{like.name}"
    if kind == "missing":
        return path
    if kind == "folder":
        path.mkdir()
        return path
    if kind == "empty":
        path.write_bytes(b"")
    elif kind == "truncated-gzip":
        path = path.with_name(path.name + ".gz")
        data = gzip.compress(like.read_bytes())
        path.write_bytes(data[: len(data) // 2])
    elif kind == "garbage":
        path.write_bytes(bytes(range(256)) * 40)
    elif kind == "bad-line" and like.suffix == ".arrow":  # a store: its body damaged, its header whole
        data = bytearray(like.read_bytes())
        data[len(data) // 3 : 2 * len(data) // 3] = bytes(len(data) // 3 + 1)[: len(data[len(data) // 3 : 2 * len(data) // 3])]
        path.write_bytes(bytes(data))
    elif kind == "bad-line":
        lines = like.read_text().splitlines(keepends=True)
        lines[min(2, len(lines) - 1)] = '{"kind": "case", "oops": [1, 2\n'
        path.write_text("".join(lines))
    return path


def _run(argv, capsys):
    capsys.readouterr()
    rc = cli_main([str(a) for a in argv])
    out = capsys.readouterr()
    return rc, out.err


def _check_one_line(rc, err, *names):
    assert rc not in (0, None), err
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for name in names:
        assert str(name) in lines[0], (name, lines[0])
    return lines[0]


#: (command line, which argument is the input under test, the good file it stands for)
INPUT_CASES = {
    "import": (["import", "{IN}", "-o", "{OUT}"], "cb"),
    "mine-primary": (
        ["mine", "--primary", "{IN}", "--secondary", "{cb}", "--threshold", "0.6",
         "--rare-below", "0.02", "-o", "{OUT}"], "cb"),
    "mine-secondary": (
        ["mine", "--primary", "{cb}", "--secondary", "{IN}", "--threshold", "0.6",
         "--rare-below", "0.02", "-o", "{OUT}"], "cb"),
    "connect-casebase": (["connect", "--case-base", "{IN}", "--problems", "{seq}", "-o", "{OUT}"], "cb"),
    "connect-problems": (["connect", "--case-base", "{cb}", "--problems", "{IN}", "-o", "{OUT}"], "seq"),
    "sequence": (["sequence", "--case-base", "{IN}", "--episode", "x", "-o", "{OUT}"], "cb"),
    "evaluate": (["evaluate", "--answers", "{IN}"], "log"),
    "evaluate-known": (["evaluate", "--answers", "{log}", "--known", "{IN}"], "seq"),
    "import-caselog": (["import", "{IN}", "-o", "{OUT}"], "log"),
    "gamelog": (["gamelog", "{IN}", "-o", "{OUTDIR}"], "log"),
    "import-to-store": (["import", "{IN}", "-o", "{OUT}.arrow"], "cb"),
    "casebase-convert": (["casebase", "convert", "{IN}", "{OUT}.arrow"], "cb"),
    "casebase-info": (["casebase", "info", "{IN}"], "cb"),
    "casebase-append": (["casebase", "append", "{store}", "{IN}"], "cb"),
    "casebase-append-to": (["casebase", "append", "{IN}", "{cb}"], "store"),
    "plot": (["plot", "{IN}", "-o", "{OUT}.png"], "seq"),
    "plot-casebase": (["plot", "--case-base", "{IN}", "--case", "x:0", "-o", "{OUT}.png"], "cb"),
    "imitate-offline": (["imitate", "--offline", "--case-base", "{IN}"], "cb"),
    "feed": (["feed", "{IN}", "--control-port", "{CTRL}"], "seq"),
    "run": (["run", "--expert", "stub-memory", "--sequences", "{IN}", "-o", "{OUT}"], "seq"),
    "serve": (["serve", "--port", "{FREE_UDP}", "--control-port", "{FREE_TCP}",
               "--case-log", "{OUT}", "--sequences", "{IN}"], "seq"),
    "experiment": (["experiment", "ordering", "--case-base", "{IN}", "--expert", "stub-memory",
                    "-o", "{OUTDIR}"], "cb"),
    "acquire": (["acquire", "--case-base", "{IN}", "--expert", "stub-memory", "--split", "0.5",
                 "--secondary", "{cb}", "-o", "{OUTDIR}"], "cb"),
    "acquire-secondary": (["acquire", "--case-base", "{cb}", "--expert", "stub-memory", "--split",
                           "0.5", "--secondary", "{IN}", "-o", "{OUTDIR}"], "cb"),
    "acquire-problems": (["acquire", "--case-base", "{cb}", "--expert", "stub-memory", "--split",
                          "0.5", "--problems", "{IN}", "-o", "{OUTDIR}"], "seq"),
}


@pytest.fixture(scope="module")
def daemon(tmp_path_factory):
    """A running ``fakeserver serve`` for ``feed`` to talk to (on TCP, as the commands below
    name it); its control port."""
    from fakeserver.commands.processes import Daemon

    d = tmp_path_factory.mktemp("daemon")
    with Daemon(["--case-log", str(d / "cases.jsonl")], control="tcp", ready_s=20) as server:
        yield server.control_port


def _argv(template, good, bad, tmp_path, ctrl=None):
    out = tmp_path / "out" / "result.jsonl"
    out.parent.mkdir(exist_ok=True)
    subst = {
        "{IN}": str(bad),
        "{OUT}": str(out),
        "{OUT}.png": str(out.with_suffix(".png")),
        "{OUT}.arrow": str(out.with_suffix(".arrow")),
        "{OUTDIR}": str(tmp_path / "out" / "campaign"),
        "{cb}": str(good["cb"]),
        "{store}": str(good["store"]),
        "{seq}": str(good["seq"]),
        "{log}": str(good["log"]),
        "{FREE_UDP}": str(free_port(socket.SOCK_DGRAM)),
        "{FREE_TCP}": str(free_port(socket.SOCK_STREAM)),
        "{CTRL}": str(ctrl),
    }
    return [subst.get(a, a) for a in template], out.parent


@pytest.mark.parametrize("kind", BAD_INPUTS)
@pytest.mark.parametrize("case", sorted(INPUT_CASES))
def test_bad_input(case, kind, good, tmp_path, capsys, request):
    template, like = INPUT_CASES[case]
    bad = _bad_input(kind, good[like], tmp_path)
    ctrl = request.getfixturevalue("daemon") if "{CTRL}" in template else None
    argv, outdir = _argv(template, good, bad, tmp_path, ctrl)
    rc, err = _run(argv, capsys)
    line = _check_one_line(rc, err, bad)
    if kind == "bad-line" and like != "store":
        assert f"{bad}:3" in line, line  # the line, where there is one
    left = [p.name for p in outdir.rglob("*") if p.is_file()]
    assert left == [] or case == "serve", left  # nothing half-written (serve's case log: its header)


#: (command line, the good files it needs): each writes the output under test
OUTPUT_CASES = {
    "import": ["import", "{krislet}", "-o", "{OUT}"],
    "sequence": ["sequence", "--case-base", "{cb}", "--episode", "{episode}", "--to", "120", "-o", "{OUT}"],
    "mine": ["mine", "--primary", "{cb}", "--secondary", "{cb}", "--threshold", "0.6",
             "--rare-below", "0.02", "-o", "{OUT}"],
    "plot": ["plot", "{seq}", "-o", "{OUT}.png"],
    "imitate-json": ["imitate", "--offline", "--case-base", "{cb}", "--split", "0.5", "--json", "{OUT}"],
    "import-arrow": ["import", "{krislet}", "-o", "{OUT}"],
    "import-parquet": ["import", "{krislet}", "-o", "{OUT}"],
    "casebase-convert-arrow": ["casebase", "convert", "{cb}", "{OUT}"],
}


@pytest.mark.parametrize("where", ["missing-folder", "a-folder", "full-disk", "io-error"])
@pytest.mark.parametrize("case", sorted(OUTPUT_CASES))
def test_unwritable_output(case, where, good, data_dir, tmp_path, capsys, monkeypatch):
    episode = json.loads(good["cb"].read_text().splitlines()[1])["id"]
    out = tmp_path / "result.jsonl"
    if case == "plot":
        out = out.with_suffix(".png")
    elif case.endswith(("-arrow", "-parquet")):
        out = out.with_suffix("." + case.rsplit("-", 1)[1])
    if where == "missing-folder":
        out = tmp_path / "no-such-folder" / out.name
    elif where == "a-folder":
        out.mkdir()
    elif where == "full-disk":
        monkeypatch.setenv("FAKESERVER_FAULTS", f"ENOSPC:after=100:match={out.name}")
    else:
        monkeypatch.setenv("FAKESERVER_FAULTS", f"EIO:match={out.name}")
    subst = {"{OUT}": str(out), "{OUT}.png": str(out), "{cb}": str(good["cb"]),
             "{seq}": str(good["seq"]), "{episode}": episode,
             "{krislet}": str(data_dir / "krislet_small_1.lsf")}
    argv = [subst.get(a, a) for a in OUTPUT_CASES[case]]
    rc, err = _run(argv, capsys)
    line = _check_one_line(rc, err, out)
    assert "cannot write" in line
    left = sorted(p.name for p in tmp_path.iterdir())
    assert left == ([out.name] if where == "a-folder" else []), left


def test_serve_on_a_busy_port_says_so(tmp_path, capsys):
    log = tmp_path / "cases.jsonl"  # not the default, in the working directory
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
        busy.bind(("127.0.0.1", 0))
        port = busy.getsockname()[1]
        rc, err = _run(["serve", "--port", port, "--control-port", free_port(socket.SOCK_STREAM), "--case-log", log], capsys)
    line = _check_one_line(rc, err, f"127.0.0.1:{port}")
    assert "address already in use" in line


def test_serve_on_a_busy_control_port_says_so(tmp_path, capsys):
    log = tmp_path / "cases.jsonl"
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        rc, err = _run(["serve", "--port", free_port(socket.SOCK_DGRAM), "--control-port", port, "--case-log", log], capsys)
    line = _check_one_line(rc, err, f"127.0.0.1:{port}")
    assert "address already in use" in line


def test_serve_control_unix_never_deletes_a_file(tmp_path, capsys):
    """A case log given as --control-unix by mistake is left alone."""
    precious = tmp_path / "cases.jsonl"
    precious.write_text("answers\n")
    rc, err = _run(["serve", "--port", free_port(socket.SOCK_DGRAM), "--control-unix", precious,
                    "--case-log", tmp_path / "log.jsonl"], capsys)
    _check_one_line(rc, err, precious)
    assert precious.read_text() == "answers\n"


def test_serve_case_log_onto_a_folder(tmp_path, capsys):
    rc, err = _run(["serve", "--port", free_port(socket.SOCK_DGRAM), "--control-port",
                    free_port(socket.SOCK_STREAM), "--case-log", tmp_path], capsys)
    assert "is a directory" in _check_one_line(rc, err, tmp_path)


def test_observe_on_a_busy_port_says_so(tmp_path, capsys):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
        busy.bind(("127.0.0.1", 0))
        port = busy.getsockname()[1]
        rc, err = _run(["observe", "--listen", f"127.0.0.1:{port}", "-o", tmp_path / "tr",
                        "--duration", "1"], capsys)
    _check_one_line(rc, err, f"127.0.0.1:{port}")


def test_experiment_report_over_a_corrupt_campaign(tmp_path, capsys):
    camp = tmp_path / "camp"
    camp.mkdir()
    (camp / "campaign.json").write_text('{"design": {"kind": "ord')
    rc, err = _run(["experiment", "report", camp], capsys)
    _check_one_line(rc, err, camp / "campaign.json")


def test_acquire_resume_over_a_corrupt_campaign_leaves_it(tmp_path, good, capsys):
    camp = tmp_path / "camp"
    camp.mkdir()
    (camp / "campaign.json").write_text("{not json")
    rc, err = _run(["acquire", "--case-base", good["cb"], "--expert", "stub-memory", "--split",
                    "0.5", "--secondary", good["cb"], "--resume", "-o", camp], capsys)
    _check_one_line(rc, err, camp / "campaign.json")
    assert (camp / "campaign.json").read_text() == "{not json"


def test_evaluate_of_an_empty_log_is_no_score(tmp_path, capsys):
    from sequences.cases.caselog import CaseLogWriter

    log = tmp_path / "cases.jsonl"
    CaseLogWriter(log).close()  # a header and nothing else
    rc, err = _run(["evaluate", "--answers", log], capsys)
    assert "no cases" in _check_one_line(rc, err, log)
