"""A state feedback u = -K x with numpy, written as docs/controllers.md shows a controller, with
no warm-up of its own: the rehearsal state (before START) is its first pass through numpy, so
sample 0 is not. K is the built-in LQR's at the 20 Hz default (`hil-bench sim --controller lqr`
prints it)."""

import numpy as np

import pendulum_hil as ph

with ph.connect() as link:
    k = np.array([-15.333188, -41.247082, -108.682781, -15.748830])
    u_max = link.config["mpc"]["u_max_n"]
    for s in link.states():
        link.send(s, float(np.clip(-(k @ np.array(s.state)), -u_max, u_max)))
