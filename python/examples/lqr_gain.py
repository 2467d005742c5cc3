"""The built-in LQR's gain (`hil-bench sim --controller lqr`) in numpy: the plant linearized
upright with its viscous friction and hinge damping, held over the period, K from the discrete
Riccati equation. Shared by lqr.py (over iceoryx2) and can_ecu.py (on the CAN bus)."""

import numpy as np


def linearize(plant: dict) -> tuple[np.ndarray, np.ndarray]:
    big_m, m = plant["cart_mass_kg"], plant["pole_mass_kg"]
    l, g = plant["half_length_m"], plant["gravity_mps2"]
    c_cart, c_hinge = plant["cart_viscous_ns_per_m"], plant["hinge_damping_nms_per_rad"]
    d = 4 * big_m + m
    a = np.array([
        [0, 1, 0, 0],
        [0, -4 * c_cart / d, -3 * m * g / d, 3 * c_hinge / (l * d)],
        [0, 0, 0, 1],
        [0, 3 * c_cart / (l * d), 3 * (big_m + m) * g / (l * d), -3 * (big_m + m) * c_hinge / (m * l * l * d)],
    ])
    b = np.array([0, 4 / d, 0, -3 / (d * l)])
    return a, b


def expm(m: np.ndarray) -> np.ndarray:
    """e^M by scaling and squaring a Taylor series (M is small here: 5 x 5)."""
    s = max(0, int(np.ceil(np.log2(max(np.linalg.norm(m, 1), 1e-300) / 0.25))))
    scaled = m / 2**s
    term, total = np.eye(len(m)), np.eye(len(m))
    for k in range(1, 30):
        term = term @ scaled / k
        total = total + term
    for _ in range(s):
        total = total @ total
    return total


def gain(config: dict) -> np.ndarray:
    a, b = linearize(config["plant"])
    dt = config["mpc"]["dt_s"]
    block = np.zeros((5, 5))
    block[:4, :4], block[:4, 4] = a * dt, b * dt
    e = expm(block)
    ad, bd = e[:4, :4], e[:4, 4]
    q, r = np.diag(config["controller"]["lqr_q"]), config["controller"]["lqr_r"]
    # The discrete Riccati equation by doubling, then two refining steps (as the built-in one).
    ak, gk, hk = ad, np.outer(bd, bd) / r, q
    for _ in range(200):
        w = np.linalg.inv(np.eye(4) + gk @ hk)
        ak, gk, hk_next = ak @ w @ ak, gk + ak @ w @ gk @ ak.T, hk + ak.T @ hk @ w @ ak
        gk, hk_next = (gk + gk.T) / 2, (hk_next + hk_next.T) / 2
        done = np.linalg.norm(hk_next - hk) <= 1e-15 * np.linalg.norm(hk_next)
        hk = hk_next
        if done:
            break
    p = hk
    for _ in range(2):
        pb = p @ bd
        p = ad.T @ p @ ad - np.outer(ad.T @ pb, pb @ ad) / (r + bd @ pb) + q
        p = (p + p.T) / 2
    return (bd @ p @ ad) / (r + bd @ p @ bd)
