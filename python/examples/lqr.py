"""The built-in LQR (`hil-bench sim --controller lqr`) in Python, numpy only: K from lqr_gain.py
(the plant linearized upright, the discrete Riccati equation), u = -K x clamped to ±mpc.u_max_n.

    hil-bench run --controller-cmd 'python3 python/examples/lqr.py'
"""

import sys

import numpy as np
from lqr_gain import gain

import pendulum_hil as ph

with ph.connect() as link:
    k = gain(link.config)
    u_max = link.config["mpc"]["u_max_n"]
    print(f"lqr.py: K = {k.tolist()}", file=sys.stderr)

    def control(s: ph.State) -> float:
        return min(max(-float(k @ np.array(s.state)), -u_max), u_max)

    # The control law runs, unsent, between START and sample 0: sample 0 finds it warm.
    for s in link.states(warm_up=control):
        link.send(s, control(s))
