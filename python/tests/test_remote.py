"""The Python end of a remote run leaves nothing behind: a RemoteLink killed while it asks to join
(its Zenoh session open) leaves no /dev/shm/<n>.zenoh (Zenoh's default shared memory made one,
which stayed after every killed target)."""

import os
import pathlib
import signal
import subprocess
import sys
import time

import pytest

SHM = pathlib.Path("/dev/shm")
# Asks a bench that is not there to join, for longer than the test waits.
JOINING = """
from pendulum_hil.remote import RemoteLink
print("opening", flush=True)
RemoteLink("tcp/127.0.0.1:9", "token", timeout_s=60)
"""


def zenoh_segments() -> set[str]:
    return {p.name for p in SHM.iterdir() if p.name.endswith(".zenoh")}


@pytest.mark.skipif(not SHM.is_dir(), reason="no /dev/shm here")
def test_a_killed_remote_link_leaves_no_shared_memory_behind() -> None:
    pytest.importorskip("zenoh")
    before = zenoh_segments()
    child = subprocess.Popen([sys.executable, "-c", JOINING], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert child.stdout is not None
        assert child.stdout.readline().strip() == "opening"
        # The session is open once Zenoh has tried the endpoint a few times.
        time.sleep(1.5)
        assert child.poll() is None, f"the link ended early: {child.stderr.read() if child.stderr else ''}"
        made = zenoh_segments() - before
    finally:
        os.kill(child.pid, signal.SIGKILL)
        child.wait()
    left = zenoh_segments() - before
    assert not made, f"the session made shared memory: {sorted(made)}"
    assert not left, f"left behind in /dev/shm: {sorted(left)}"
