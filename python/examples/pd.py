"""A hand-tuned state feedback in ten lines, no dependencies: push the cart under the pendulum
(theta) and back to the middle (y). Gains for the default plant at 20 Hz (the LQR's, rounded).

    hil-bench run --controller-cmd 'python3 python/examples/pd.py' --x0 0,0,0.2,0
"""

import pendulum_hil as ph

K_Y, K_Y_DOT, K_THETA, K_THETA_DOT = -15.0, -40.0, -110.0, -16.0

with ph.connect() as link:
    u_max = link.config["mpc"]["u_max_n"]
    for s in link.states():
        y, y_dot, theta, theta_dot = s.state
        u = -(K_Y * y + K_Y_DOT * y_dot + K_THETA * theta + K_THETA_DOT * theta_dot)
        link.send(s, max(-u_max, min(u_max, u)))
