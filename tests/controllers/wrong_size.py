"""A controller built against another ForceMsg: one field more, the same type name."""

import ctypes

import pendulum_hil as ph
from pendulum_hil import messages


NAME = messages.ForceMsg.type_name()


class LongerForceMsg(ctypes.Structure):
    _fields_ = messages.ForceMsg._fields_ + [("extra", ctypes.c_uint64)]

    @staticmethod
    def type_name() -> str:
        return NAME


messages.ForceMsg = LongerForceMsg
with ph.connect() as link:
    for s in link.states():
        link.send(s, 0.0)
