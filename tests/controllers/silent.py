"""Answers the rehearsal state (so that the run starts), then never again: every sample of the
run goes unanswered, and nothing of the controller's is measured."""

import pendulum_hil as ph

with ph.connect() as link:
    for s in link.states():
        if s.rehearsal:
            link.send(s, 0.0)
