"""Answers 0 N to every state and, after each answer, writes the CPU time it has used so far
(time.process_time(), s) to the file argv[1]: what hil-bench reports of it can be checked
against its own count, also when a fault kills it."""

import sys
import time

import pendulum_hil as ph

out = sys.argv[1]
with ph.connect() as link:
    for s in link.states():
        link.send(s, 0.0)
        with open(out, "w") as f:
            f.write(repr(time.process_time()))
