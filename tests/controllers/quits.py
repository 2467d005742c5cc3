"""Answers with zero force until 1 s into the run, then exits with status 3 without a word."""

import os

import pendulum_hil as ph

with ph.connect() as link:
    for s in link.states():
        if s.seq * link.dt_s >= 1.0:
            os._exit(3)
        link.send(s, 0.0)
