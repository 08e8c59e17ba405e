"""``fakeserver plot``: a sequence or a problem drawn on the field, PNG or SVG; bad
arguments get one clear error."""

from __future__ import annotations

import pytest

from expert_adapters.simulation import observed_case_base
from fakeserver.commands.cli import main
from fakeserver.commands.plot import plot_sequence
from sequences.cases.case import write_casebase
from sequences.cases.seqfile import write_sequences
from sequences.experiments import designs as X


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("plot")
    cb = observed_case_base("memory", episodes=1, cycles=200, seed=0)
    write_casebase(tmp / "cb.jsonl", cb)
    trials = X.connecting_trials(cb, runs=1, per_run=3, seed=0)
    write_sequences(tmp / "seq.jsonl", [t.sequence for t in trials])
    return tmp, cb, trials


def test_a_sequence_is_drawn_with_its_strip_and_similarity(files, tmp_path):
    tmp, _cb, trials = files
    seq = next(t.sequence for t in trials if t.condition == "with")
    measured = plot_sequence(tmp_path / "s.png", seq)
    assert measured["problems"] == len(seq) and measured["localised"] == len(seq)
    assert measured["similarity"][-1] == pytest.approx(1.0)  # the target against itself
    assert (tmp_path / "s.png").read_bytes()[:4] == b"\x89PNG"
    assert (tmp_path / "s.png").stat().st_size > 20_000


def test_the_command_draws_png_and_svg(files, tmp_path, capsys):
    tmp, _cb, trials = files
    tid = trials[0].id
    assert (
        main(["plot", str(tmp / "seq.jsonl"), "--sequence", tid, "-o", str(tmp_path / "a.png")])
        == 0
    )
    assert (
        main(
            [
                "plot",
                str(tmp / "seq.jsonl"),
                "--sequence",
                tid,
                "--step",
                "2",
                "-o",
                str(tmp_path / "b.svg"),
            ]
        )
        == 0
    )
    assert "<svg" in (tmp_path / "b.svg").read_text()[:400]
    assert (
        main(
            [
                "plot",
                "--case-base",
                str(tmp / "cb.jsonl"),
                "--case",
                "sim-memory-0:40",
                "-o",
                str(tmp_path / "c.png"),
            ]
        )
        == 0
    )
    assert (tmp_path / "c.png").stat().st_size > 10_000


@pytest.mark.parametrize(
    "argv, code, says",
    [
        (["--sequence", "nope"], 1, "no sequence 'nope'"),
        (["--step", "999"], 2, "--step must be"),
        (["-o", "x.jpg"], 2, ".png or .svg"),
    ],
)
def test_bad_arguments_get_one_clear_error(files, tmp_path, capsys, argv, code, says):
    tmp, _cb, _trials = files
    args = ["plot", str(tmp / "seq.jsonl"), *argv]
    if "-o" not in argv:
        args += ["-o", str(tmp_path / "x.png")]
    assert main(args) == code
    assert says in capsys.readouterr().err


def test_a_case_needs_its_case_base(capsys, tmp_path):
    assert main(["plot", "--case", "e:1", "-o", str(tmp_path / "x.png")]) == 2
    assert "--case needs --case-base" in capsys.readouterr().err


def test_evaluate_draws_the_cases_answered_otherwise(tmp_path, capsys):
    """fakeserver evaluate --pictures: each case of the log answered otherwise than known,
    drawn as the expert was shown it."""
    from sequences.cases.caselog import CaseLogWriter, CaseRecord, ClientRef
    from sequences.cases.problem import Action, Problem

    cb = observed_case_base("memory", episodes=1, cycles=40, seed=0)
    log = tmp_path / "cases.jsonl"
    writer = CaseLogWriter(log)
    for k, c in enumerate(cb.episodes[0].cases[:6]):
        answered = c.action if k % 2 else Action("turn", (33.0,)) if c.action.name != "turn" else Action("dash", (5.0,))
        writer.write_case(CaseRecord("s", 1, k, "target", k, c.time, ClientRef("Stub", 7), Problem(c.scene, c.time),
                                     answered, answer=c.action))
    writer.close()
    assert main(["evaluate", "--answers", str(log), "--pictures", str(tmp_path / "pics"), "--most", "2"]) == 0
    out = capsys.readouterr().out
    assert out.count("answered") >= 2 and len(list((tmp_path / "pics").glob("case-*.png"))) == 2


def test_without_matplotlib_reports_say_so_and_asked_pictures_are_refused(
    files, tmp_path, monkeypatch, capsys
):
    """The ``plot`` extra not installed (matplotlib cannot be imported): a report is written
    whole without its pictures and says why; a command asked for a picture fails at once."""
    import json
    import sys

    from fakeserver.commands.experiment_report import write_report
    from fakeserver.commands.plots import NOT_DRAWN, available

    tmp, _cb, _trials = files
    a = lambda k, ans: X.Answer("t", "connecting", "with", 0, 0, k, ans)  # noqa: E731
    scores = X.score([a("dash", "dash"), a("turn", "dash")], rare="kick")
    (tmp_path / "with").mkdir()
    (tmp_path / "without").mkdir()
    write_report(tmp_path / "with", scores, {"experiment": "connecting"})
    assert json.loads((tmp_path / "with" / "report.json").read_text())["plots"]
    assert NOT_DRAWN not in (tmp_path / "with" / "report.md").read_text()

    monkeypatch.setitem(sys.modules, "matplotlib", None)  # as if not installed
    assert not available()
    write_report(tmp_path / "without", scores, {"experiment": "connecting"})
    text = (tmp_path / "without" / "report.md").read_text()
    assert NOT_DRAWN in text and "![" not in text and "| with connecting |" in text
    assert json.loads((tmp_path / "without" / "report.json").read_text())["plots"] == []
    assert not list((tmp_path / "without").rglob("*.png"))
    capsys.readouterr()
    assert main(["plot", str(tmp / "seq.jsonl"), "-o", str(tmp_path / "a.png")]) == 2
    assert "pip install 'rcss-fakeserver[plot]'" in capsys.readouterr().err
    assert not (tmp_path / "a.png").exists()
