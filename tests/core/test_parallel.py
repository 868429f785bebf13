"""Data-parallel process groups: workers do not outlive a launcher that was killed."""
import os
import signal
import subprocess
import sys
import time

LAUNCHER = """
import sys
from nff_vision.core.parallel import launch
from tests.core.test_parallel import write_pid_and_wait
if __name__ == "__main__":
    launch(2, write_pid_and_wait, sys.argv[1])
"""


def write_pid_and_wait(folder: str) -> None:
    from nff_vision.core.parallel import rank_world

    with open(os.path.join(folder, f"rank{rank_world()[0]}.pid"), "w") as f:
        f.write(str(os.getpid()))
    time.sleep(600)


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie (exited, not yet reaped) is gone too
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(") ")[1][0] != "Z"
    except FileNotFoundError:
        return False


def ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def test_workers_exit_when_their_launcher_is_killed(tmp_path):
    # torch's spawn sends its workers SIGINT when the launcher dies; a job started in the background by a
    # non-interactive shell (``nohup nff ... &``) ignores SIGINT, and so do its workers
    proc = subprocess.Popen([sys.executable, "-c", LAUNCHER, str(tmp_path)], cwd=os.getcwd(),
                            preexec_fn=ignore_sigint)
    try:
        deadline = time.monotonic() + 120
        while len(list(tmp_path.glob("rank*.pid"))) < 2:
            assert proc.poll() is None and time.monotonic() < deadline, "the workers did not start"
            time.sleep(0.2)
        pids = [int(p.read_text()) for p in sorted(tmp_path.glob("rank*.pid"))]
        assert all(alive(p) for p in pids)
        proc.send_signal(signal.SIGKILL)  # the launcher cannot clean up
        proc.wait()
        deadline = time.monotonic() + 30
        while any(alive(p) for p in pids) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not any(alive(p) for p in pids), "workers outlived their launcher"
    finally:
        proc.kill()
        for p in tmp_path.glob("rank*.pid"):
            try:
                os.kill(int(p.read_text()), signal.SIGKILL)
            except (ProcessLookupError, ValueError):
                pass
