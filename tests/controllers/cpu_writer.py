"""Answers 0 N to every state and, after each answer, writes the CPU time it has used so far
(time.process_time(), s) to the file argv[1]: what hil-bench reports of it can be checked
against its own count, also when a fault kills it."""

import os
import sys
import time

import pendulum_hil as ph

out = sys.argv[1]
with ph.connect() as link:
    for s in link.states():
        link.send(s, 0.0)
        # Written aside and renamed: a kill between the truncation and the write of the file
        # itself left it empty (seen once); a rename is all or nothing.
        with open(out + ".tmp", "w") as f:
            f.write(repr(time.process_time()))
        os.replace(out + ".tmp", out)
