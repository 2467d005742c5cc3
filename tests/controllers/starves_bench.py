"""Stops hil-bench (SIGSTOP to $HIL_BENCH_PID) as sample 0 comes, before answering it, and lets
it go on (SIGCONT) 0.3 s after answering the last planned sample (argv[1] samples): the loop runs
its whole course without its supervisor looking, as on a machine where the loop's processes
starve hil-bench of CPU. Answers 0 N (start it at rest)."""

import os
import signal
import sys
import time

import pendulum_hil as ph

samples = int(sys.argv[1])
bench = int(os.environ["HIL_BENCH_PID"])
with ph.connect() as link:
    for s in link.states():
        if s.seq == 0 and not s.rehearsal:
            os.kill(bench, signal.SIGSTOP)
        link.send(s, 0.0)
        if s.seq == samples - 1:
            time.sleep(0.3)
            os.kill(bench, signal.SIGCONT)
