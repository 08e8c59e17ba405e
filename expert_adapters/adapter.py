"""Launching real agent binaries from a command template.

A template is a command line with ``{host}``, ``{port}``, ``{team}``, ``{unum}`` and
``{goalie}`` placeholders (``{goalie}`` is the preset's goalie flag, or nothing), run in a
working directory with extra environment variables. The adapter starts the process, keeps its
stdout and stderr in files, and stops it cleanly: terminate, then kill after a grace period,
only the processes it started (its own process group).

Presets (point one at your own build with ``--expert-dir``):

* ``krislet``: ``java -cp {dir} Krislet -host {host} -port {port} -team {team}``
* ``cmunited``: ``{dir}/orcaclient {goalie} -file client.conf -file orca.conf -file
  server.conf -host {host} -port {port} -team_name {team}`` with goalie ``-goalie``, run in
  ``{dir}`` (ORCA 2001, of the CMUnited-99 lineage; its configuration files are relative), on
  a server with ``player::player_types=7 player::allow_mult_default_type=true`` (ORCA keeps
  7 player types; those options are added unless given);
* ``helios``: ``{dir}/sample_player --player-config {dir}/player.conf --config_dir
  {dir}/formations-dt -h {host} -p {port} -t {team} {goalie}`` with goalie ``-g`` (helios-base;
  ``{dir}`` is the directory with ``sample_player`` and its formations, e.g. ``build/bin``)
* ``trilearn``: ``{dir}/trilearn_player -number {unum} -host {host} -port {port} -team {team}
  -f formations.conf -c player.conf``, run in ``{dir}`` (the UvA Trilearn 2003 base code's
  ``src``; its formation slot is ``-number``, slot 1 the goalie), on a server with
  ``player::player_types=7`` (it keeps 7 player types; added unless given);
* ``stub-reactive``, ``stub-memory``: this project's stub agents.
"""

from __future__ import annotations

import contextlib
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import attrs

__all__ = ["AgentSpec", "AgentProcess", "Preset", "PRESETS", "spec_from"]

@attrs.frozen
class Preset:
    template: str
    goalie_flag: str = ""
    #: the agent runs in ``{dir}`` (it reads files relative to it)
    in_dir: bool = False
    #: rcssserver options the agent needs from the server (added unless given)
    server_options: tuple[str, ...] = ()


PRESETS = {
    "krislet": Preset("java -cp {dir} Krislet -host {host} -port {port} -team {team}"),
    "cmunited": Preset(
        "{dir}/orcaclient {goalie} -file client.conf -file orca.conf -file server.conf "
        "-host {host} -port {port} -team_name {team}",
        "-goalie",
        in_dir=True,
        server_options=("player::player_types=7", "player::allow_mult_default_type=true"),
    ),
    "trilearn": Preset(
        "{dir}/trilearn_player -number {unum} -host {host} -port {port} -team {team} "
        "-f formations.conf -c player.conf",
        in_dir=True,
        server_options=("player::player_types=7",),
    ),
    "helios": Preset(
        "{dir}/sample_player --player-config {dir}/player.conf --config_dir {dir}/formations-dt "
        "-h {host} -p {port} -t {team} {goalie}",
        "-g",
    ),
    "stub-reactive": Preset(
        f"{shlex.quote(sys.executable)} -m expert_adapters.stub --host {{host}} --port {{port}} "
        "--team {team} --policy reactive {goalie}",
        "--goalie",
    ),
    "stub-memory": Preset(
        f"{shlex.quote(sys.executable)} -m expert_adapters.stub --host {{host}} --port {{port}} "
        "--team {team} --policy memory {goalie}",
        "--goalie",
    ),
}


@attrs.frozen
class AgentSpec:
    template: str
    goalie_flag: str = ""
    cwd: str | None = None
    env: tuple[tuple[str, str], ...] = ()
    directory: str = "."
    server_options: tuple[str, ...] = ()

    def command(self, host: str, port: int, team: str, unum: int, goalie: bool) -> list[str]:
        text = self.template.format(
            host=host,
            port=port,
            team=team,
            unum=unum,
            goalie=self.goalie_flag if goalie else "",
            dir=self.directory,
        )
        return shlex.split(text)


def spec_from(
    expert: str,
    directory: str | None = None,
    cwd: str | None = None,
    env: dict[str, str] | None = None,
) -> AgentSpec:
    """A preset's name, or a command template of one's own."""
    directory = directory or "."
    if expert in PRESETS:
        preset = PRESETS[expert]
    else:
        if "{port}" not in expert:
            raise ValueError(
                f"{expert!r} is neither a preset ({', '.join(PRESETS)}) nor a template with {{port}}"
            )
        preset = Preset(expert)
    if cwd is None and preset.in_dir:
        cwd = directory
    return AgentSpec(
        preset.template,
        preset.goalie_flag,
        cwd,
        tuple(sorted((env or {}).items())),
        directory,
        preset.server_options,
    )


class AgentProcess:
    """One running agent; stdout and stderr go to ``logdir/agent-N.out`` / ``.err``."""

    def __init__(
        self,
        spec: AgentSpec,
        host: str,
        port: int,
        team: str,
        unum: int,
        goalie: bool,
        logdir: Path,
        number: int,
    ) -> None:
        self.spec = spec
        self.args = (host, port, team, unum, goalie)
        self.logdir = Path(logdir)
        self.number = number
        self.proc: subprocess.Popen | None = None

    def start(self) -> None:
        self.logdir.mkdir(parents=True, exist_ok=True)
        out = (self.logdir / f"agent-{self.number}.out").open("ab")
        err = (self.logdir / f"agent-{self.number}.err").open("ab")
        env = {**os.environ, **dict(self.spec.env)}
        try:
            self.proc = subprocess.Popen(
                self.spec.command(*self.args),
                cwd=self.spec.cwd,
                env=env,
                stdout=out,
                stderr=err,
                start_new_session=True,
            )
        except OSError as exc:
            raise RuntimeError(
                f"cannot start {self.spec.command(*self.args)[0]!r}: {exc.strerror}"
            ) from None
        finally:
            out.close()
            err.close()

    @property
    def running(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def stop(self, grace: float = 3.0) -> int | None:
        """Terminate the agent's process group; kill it after ``grace`` seconds."""
        if self.proc is None:
            return None
        if self.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.proc.pid, signal.SIGTERM)
            deadline = time.monotonic() + grace
            while self.proc.poll() is None and time.monotonic() < deadline:
                time.sleep(0.05)
            if self.proc.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=5)
        return self.proc.returncode

    def restart(self) -> None:
        self.stop()
        self.start()
