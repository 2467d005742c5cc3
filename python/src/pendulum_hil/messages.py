"""The messages of a run as ctypes structures, field for field the `#[repr(C)]` structs of
`hil-core/src/messages.rs` (docs/protocol.md gives every offset; a test checks all three agree).
Each carries the iceoryx2 type name the Rust side declares: a service opened with another
layout or name is refused by iceoryx2."""

import ctypes


class StateMsg(ctypes.Structure):
    """The plant's state at one control sample (plant-proc or can-bridge -> the controller)."""

    _fields_ = [
        ("seq", ctypes.c_uint64),  # control sample k
        ("sampled_ns", ctypes.c_uint64),  # when the state was sampled, CLOCK_MONOTONIC ns
        ("sent_ns", ctypes.c_uint64),  # when it was sent, ns
        ("state", ctypes.c_double * 4),  # y m, y_dot m/s, theta rad, theta_dot rad/s
    ]

    @staticmethod
    def type_name() -> str:
        return "pendulum_hil::StateMsg/v1"


class ForceMsg(ctypes.Structure):
    """The controller's answer to one state (the controller -> plant-proc or can-bridge)."""

    _fields_ = [
        ("seq", ctypes.c_uint64),  # the sample this force answers
        ("sampled_ns", ctypes.c_uint64),  # the state's sampled_ns, copied
        ("state_sent_ns", ctypes.c_uint64),  # the state's sent_ns, copied
        ("received_ns", ctypes.c_uint64),  # when the controller received the state, ns
        ("sent_ns", ctypes.c_uint64),  # when the controller sent this force, ns
        ("force_n", ctypes.c_double),  # force to apply, N
        ("solve_ns", ctypes.c_uint64),  # the controller's step, ns (0: received -> sent counts)
        ("path", ctypes.c_uint32),  # how it was computed: PATH_EXTERNAL, or PATH_USER and up
        ("iterations", ctypes.c_uint32),  # solver iterations (0 where nothing iterates)
    ]

    @staticmethod
    def type_name() -> str:
        return "pendulum_hil::ForceMsg/v2"


class Command(ctypes.Structure):
    """hil-bench -> every process of the run."""

    _fields_ = [
        ("kind", ctypes.c_uint32),  # START, SAFE, STOP or REHEARSE
        ("start_ns", ctypes.c_uint64),  # START: the time of sample 0, ns
    ]

    @staticmethod
    def type_name() -> str:
        return "pendulum_hil::Command/v1"


START = 1
SAFE = 2
STOP = 3
# STOP's start_ns (over Zenoh, its after_ns): how the run ended at the bench (hil_core's Command::END_).
END_COMPLETED = 0
END_INTERRUPTED = 1
END_FAILED = 2
END_FELL = 3
END_SHORT = 4
REHEARSE = 4

# StateMsg.seq of the rehearsal state, sent before START and answered under the same seq (untimed,
# never applied); the package hands it to your loop as sample 0 with State.rehearsal True, so that
# sample 0 finds your code warm.
REHEARSAL_SEQ = 2**64 - 1

# ForceMsg.path: the codes the bench names in its report.
PATH_FAST = 0
PATH_CLARABEL = 1
PATH_FAILED = 2
PATH_NONE = 3
PATH_LQR = 4
PATH_EXTERNAL = 5
PATH_ACTIVE_SET = 6
PATH_USER = 100
