"""A board on the CAN bus that misbehaves on purpose (for tests/tests/can.rs): the LQR of
python/examples/lqr_gain.py, as python/examples/can_ecu.py, with one of

    --never-engage       listens, sends nothing (the drive is never put in closed loop)
    --silent-after S     answers the samples before S seconds (of samples), then nothing
    --late-every N       sleeps --late-s (default 0.030) before answering samples N-1, 2N-1, ...
    --oversize-from S    from S seconds on, for --oversize-for (default 0.2 s), asks for 1000
                         times the force limit
    --nan-at S           answers the first sample at or after S seconds with a NaN torque
    --garbage            after engaging, sends the drive frames it cannot use: a 3-byte and a
                         NaN Set_Input_Torque, the torque id as a 29-bit and as a remote frame
    --tag                writes its count of the sample it answers (mod 256) into the 8 lowest
                         mantissa bits of each finite torque (a change of at most 3e-5 of it),
                         so a test can tell which sample an answer was for: a torque frame
                         carries no sample number

It counts the samples from the first encoder pair it sees (it engages before the run starts,
so its count is the plant's)."""

import argparse, math, os, signal, struct, sys, time, tomllib

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "../../python/examples"))
import can  # noqa: E402
import numpy as np  # noqa: E402
from lqr_gain import gain  # noqa: E402

parser = argparse.ArgumentParser()
parser.add_argument("--never-engage", action="store_true")
parser.add_argument("--silent-after", type=float)
parser.add_argument("--late-every", type=int)
parser.add_argument("--late-s", type=float, default=0.030)
parser.add_argument("--oversize-from", type=float)
parser.add_argument("--oversize-for", type=float, default=0.2)
parser.add_argument("--garbage", action="store_true")
parser.add_argument("--nan-at", type=float)
parser.add_argument("--tag", action="store_true")
args = parser.parse_args()

with open(os.environ["HIL_CONFIG"], "rb") as f:
    config = tomllib.load(f)
c, u_max, k, dt_s = config["can"], config["mpc"]["u_max_n"], gain(config), config["mpc"]["dt_s"]
cart, pendulum = int(os.environ["HIL_CART_NODE"]), int(os.environ["HIL_PENDULUM_NODE"])
m_per_rev = 2 * math.pi * c["pulley_radius_m"]
bus = can.Bus(interface="socketcan", channel=os.environ["HIL_CAN_IF"])
send = lambda cmd, data: bus.send(can.Message(arbitration_id=cart << 5 | cmd, data=data, is_extended_id=False))
signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))


def answer_samples() -> None:
    y, sample = None, 0
    while True:
        m = bus.recv()
        node, cmd = m.arbitration_id >> 5, m.arbitration_id & 0x1F
        if len(m.data) != 8:
            continue
        if node == cart and cmd == 0x01 and m.data[4] == 1 and not any(m.data[:4]):
            send(0x07, struct.pack("<Ixxxx", 8))  # idle without an error: the engaging was lost
        if cmd != 0x09:
            continue
        pos_rev, vel_rev_s = struct.unpack("<ff", m.data)
        if node == cart:
            y = ((pos_rev - c["cart_zero_rev"]) * m_per_rev, vel_rev_s * m_per_rev)
        elif node == pendulum and y is not None:
            x = np.array([*y, (pos_rev - c["pendulum_zero_rev"]) * 2 * math.pi, vel_rev_s * 2 * math.pi])
            y, k_sample, sample = None, sample, sample + 1
            if args.silent_after is not None and k_sample * dt_s >= args.silent_after:
                continue
            if args.late_every and k_sample % args.late_every == args.late_every - 1:
                time.sleep(args.late_s)
            force_n = min(max(-float(k @ x), -u_max), u_max)
            t_s = k_sample * dt_s
            if args.oversize_from is not None and args.oversize_from <= t_s < args.oversize_from + args.oversize_for:
                force_n = 1000 * u_max
            if args.nan_at is not None and t_s >= args.nan_at:
                force_n, args.nan_at = float("nan"), None
            torque = struct.pack("<f", force_n * c["pulley_radius_m"])
            if args.tag and math.isfinite(force_n):
                bits = struct.unpack("<I", torque)[0]
                torque = struct.pack("<I", (bits & ~0xFF) | (k_sample & 0xFF))
            send(0x0E, torque + bytes(4))


try:
    while args.never_engage:
        bus.recv()
    while bus.recv().arbitration_id != cart << 5 | 0x01:  # the drive's heartbeat: engage it
        pass
    send(0x18, b"")
    send(0x07, struct.pack("<Ixxxx", 8))
    if args.garbage:
        torque_id = cart << 5 | 0x0E
        send(0x0E, b"\x00\x00\x00")
        send(0x0E, struct.pack("<fxxxx", float("nan")))
        bus.send(can.Message(arbitration_id=torque_id, data=bytes(8), is_extended_id=True))
        bus.send(can.Message(arbitration_id=torque_id, is_remote_frame=True, dlc=8, is_extended_id=False))
    answer_samples()
finally:
    bus.shutdown()
