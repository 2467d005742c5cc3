"""Answers every state, but sleeps 40 ms first on every sample whose seq ends in 5 (5, 15, 25,
...): at 20 Hz those answers come 15 ms past the 25 ms deadline."""

import time

import pendulum_hil as ph

with ph.connect() as link:
    for s in link.states():
        if s.seq % 10 == 5:
            time.sleep(0.040)
        link.send(s, 0.0)
