"""Answers every state 30 ms after it came (argv[1] seconds, default 0.030): at 20 Hz every
answer misses the 25 ms deadline, and none is applied at its sample."""

import sys
import time

import pendulum_hil as ph

late_s = float(sys.argv[1]) if len(sys.argv) > 1 else 0.030
with ph.connect() as link:
    for s in link.states():
        if not s.rehearsal:
            time.sleep(late_s)
        link.send(s, 0.0)
