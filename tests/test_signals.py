"""`epgsim run` on SUMO interrupted while its decisions play (its world in node processes,
`epgsim.branching.nodes`): SIGTERM exits 143 and Ctrl-C 130 after an orderly shutdown, one line
on stderr and no traceback from any process, every process of the run ended and nothing left
in its temporary directory; a SIGKILL'd run's process tree ends on its own, quietly."""

import contextlib
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
import yaml

from epgsim.branching import nodes

pytestmark = [pytest.mark.slow, pytest.mark.skipif(not nodes.supported(), reason="nodes need Linux")]

#: a small road, a short warm-up and a run far longer than the test waits: the signal always
#: arrives while decisions are being played
SCENARIO = {
    "name": "tiny_signals", "backend": "sumo", "seed": 2, "duration_s": 120,
    "road": {"type": "straight", "lanes": 3, "length_m": 800,
             "bottleneck": {"start_x_m": 650, "length_m": 100, "speed_limit_mps": 9.0}},
    "traffic": {"demand_vph_per_lane": [1800, 1900, 2000], "warmup_s": 30,
                "mix": {"car": 0.8, "truck": 0.15, "motorcycle": 0.05}},
    "ego": {"lane": 1, "start_x_m": 350},
    "plans": [{"name": "keep", "kind": "keep"}, {"name": "decelerate", "kind": "decelerate"},
              {"name": "change_left", "kind": "change_left"}],
}


def processes_of(sid: int) -> dict[int, str]:
    """The processes whose POSIX sid is ``sid`` (the run is started as the leader of a new
    one, and every process it starts stays in it), the leader left out: pid -> state letter (Z:
    a zombie)."""
    found = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit() or int(d.name) == sid:
            continue
        try:
            stat = (d / "stat").read_text()
        except OSError:  # gone meanwhile
            continue
        fields = stat[stat.rfind(")") + 2:].split()
        if int(fields[3]) == sid:
            found[int(d.name)] = fields[0]
    return found


def alive(sid: int) -> dict[int, str]:
    return {pid: st for pid, st in processes_of(sid).items() if st not in "ZX"}


def wait_until(condition, timeout_s: float, step_s: float = 0.1) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(step_s)
    return condition()


def _leader_with_default_sigint() -> None:
    """The child: the leader of a new POSIX sid (setsid), with SIGINT at its default (a
    shell runs background jobs with SIGINT ignored: not the run)."""
    os.setsid()
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.fixture
def start_run(tmp_path):
    """Starts `epgsim run` as the leader of a new POSIX sid, its temporary files (the SUMO work directory
    and the nodes' sockets) in a directory of a short path (pytest's ``tmp_path`` is too long for
    a socket's, and the nodes would use abstract ones); returns (the process, that directory) once
    decisions are being played. Whatever of the run is still there at the end is killed."""
    started = []
    with tempfile.TemporaryDirectory(prefix="epgsim-signals-") as d:
        yield lambda: started.append(_start(tmp_path, Path(d))) or started[-1]
        for p, _ in started:
            for pid in [p.pid, *alive(p.pid)]:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
            p.wait(timeout=10)


def _start(tmp_path: Path, tmp: Path):
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(SCENARIO))
    out, err = (tmp_path / "stdout").open("w"), (tmp_path / "stderr").open("w")
    p = subprocess.Popen([sys.executable, "-m", "epgsim.cli", "run", str(f), "--out", str(tmp_path / "out"),
                          "--workers", "2"], env={**os.environ, "TMPDIR": str(tmp)}, stdout=out, stderr=err,
                         preexec_fn=_leader_with_default_sigint)
    out.close()
    err.close()
    assert wait_until(lambda: list(tmp.glob("epgsim-sumo-*/n-*.sock")) or p.poll() is not None, 60), \
        "no simulation node within 60 s"
    assert p.poll() is None, (tmp_path / "stderr").read_text()
    time.sleep(1.0)  # a few decisions: branches, continuations, jobs under way
    assert p.poll() is None, (tmp_path / "stderr").read_text()
    assert len(alive(p.pid)) >= 3  # the root, nodes, the resource tracker: what must end
    return p, tmp


def check_clean_exit(p, tmp_path: Path, tmp: Path, code: int, line: str) -> None:
    rc = p.wait(timeout=60)
    stderr = (tmp_path / "stderr").read_text()
    assert rc == code, stderr
    assert "Traceback" not in stderr and "Error" not in stderr, stderr
    assert [s for s in stderr.splitlines() if s.strip()][-1:] == [line]  # the last word: one line
    # every process of the run ended with it (the resource tracker a moment later)
    assert wait_until(lambda: not alive(p.pid), 5), alive(p.pid)
    assert list(tmp.iterdir()) == []  # the work directory removed, sockets and all
    out = tmp_path / "out"
    if out.exists():  # no partial file: only the run's "unfinished" marker, no temporary file
        assert not list(out.glob(".*.tmp")) and not (out / "summary.json").exists()


def test_sigterm_while_decisions_play_ends_the_run_cleanly(tmp_path, start_run):
    p, tmp = start_run()
    p.send_signal(signal.SIGTERM)  # to the main process only (kill PID)
    check_clean_exit(p, tmp_path, tmp, 143, "terminated")


def test_ctrl_c_while_decisions_play_ends_the_run_cleanly(tmp_path, start_run):
    p, tmp = start_run()
    os.killpg(p.pid, signal.SIGINT)  # what a terminal does: to the whole foreground group
    check_clean_exit(p, tmp_path, tmp, 130, "aborted")


def test_a_killed_run_leaves_no_process_and_no_traceback(tmp_path, start_run):
    p, tmp = start_run()
    p.kill()  # no shutdown at all: the root sees its parent gone and ends the tree, and it does
    # while the dead main process is not yet waited for (a zombie, which signal 0 finds alive)
    assert wait_until(lambda: not alive(p.pid), 10), alive(p.pid)
    assert p.wait(timeout=10) == -signal.SIGKILL
    stderr = (tmp_path / "stderr").read_text()  # the nodes write here too
    assert "Traceback" not in stderr, stderr
