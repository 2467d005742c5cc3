"""A controller board on the CAN bus, in Python on python-can: the LQR of lqr_gain.py on the two
encoders' estimates, answered with Set_Input_Torque to the cart drive (ODrive CAN Simple; the
frames are in docs/can.md). Every line below is one a microcontroller's C would have too.

    hil-bench run --mode can --controller bus --controller-cmd 'python3 python/examples/can_ecu.py'
"""

import math, os, signal, struct, sys, tomllib

import can
import numpy as np
from lqr_gain import gain

HEARTBEAT, SET_AXIS_STATE, ENCODER_ESTIMATES, SET_INPUT_TORQUE, CLEAR_ERRORS = 0x01, 0x07, 0x09, 0x0E, 0x18
IDLE, CLOSED_LOOP = 1, 8

with open(os.environ["HIL_CONFIG"], "rb") as f:
    config = tomllib.load(f)
c, u_max, k = config["can"], config["mpc"]["u_max_n"], gain(config)
cart, pendulum = int(os.environ["HIL_CART_NODE"]), int(os.environ["HIL_PENDULUM_NODE"])
m_per_rev = 2 * math.pi * c["pulley_radius_m"]
bus = can.Bus(interface="socketcan", channel=os.environ["HIL_CAN_IF"])
send = lambda cmd, data: bus.send(can.Message(arbitration_id=cart << 5 | cmd, data=data, is_extended_id=False))
signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))  # the bench ends the run with SIGTERM
try:
    while bus.recv().arbitration_id != cart << 5 | HEARTBEAT:  # the drive is there: engage it
        pass
    send(CLEAR_ERRORS, b"")
    send(SET_AXIS_STATE, struct.pack("<Ixxxx", CLOSED_LOOP))
    y = None
    while True:
        m = bus.recv()
        node, cmd = m.arbitration_id >> 5, m.arbitration_id & 0x1F
        if m.is_extended_id or len(m.data) != 8:
            continue
        if node == cart and cmd == HEARTBEAT and m.data[4] == IDLE and not any(m.data[:4]):
            send(SET_AXIS_STATE, struct.pack("<Ixxxx", CLOSED_LOOP))  # idle, no error: a lost frame
        if cmd != ENCODER_ESTIMATES:
            continue
        pos_rev, vel_rev_s = struct.unpack("<ff", m.data)
        if node == cart:  # the cart's pair comes first, then the pendulum's: a sample
            y = ((pos_rev - c["cart_zero_rev"]) * m_per_rev, vel_rev_s * m_per_rev)
        elif node == pendulum and y is not None:
            x = np.array([*y, (pos_rev - c["pendulum_zero_rev"]) * 2 * math.pi, vel_rev_s * 2 * math.pi])
            force_n = min(max(-float(k @ x), -u_max), u_max)
            send(SET_INPUT_TORQUE, struct.pack("<fxxxx", force_n * c["pulley_radius_m"]))
            y = None
finally:
    send(SET_AXIS_STATE, struct.pack("<Ixxxx", IDLE))
    bus.shutdown()
