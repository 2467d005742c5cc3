"""Answers every state with seq + 1000, a sample the plant never sent (a protocol violation);
with HIL_STOP_ANSWERING_AT=N it answers correctly up to sample N - 1 and then falls silent. The
rehearsal state (before START) it answers correctly, unless HIL_WRONG_REHEARSAL is set: then
with seq 7."""

import dataclasses
import os

import pendulum_hil as ph

silent_from = int(os.environ.get("HIL_STOP_ANSWERING_AT", "-1"))

with ph.connect() as link:
    for s in link.states():
        if s.rehearsal:
            link.send(dataclasses.replace(s, seq=7) if os.environ.get("HIL_WRONG_REHEARSAL") else s, 0.0)
        elif silent_from < 0:
            link.send(dataclasses.replace(s, seq=s.seq + 1000), 0.0)
        elif s.seq < silent_from:
            link.send(s, 0.0)
