"""Answers every sample twice: first with zero force, then with -500 N for the same seq.
The plant must apply the first and count the second (docs/protocol.md, answers)."""

import pendulum_hil as ph

with ph.connect() as link:
    for s in link.states():
        link.send(s, 0.0)
        link.send(s, -500.0)
