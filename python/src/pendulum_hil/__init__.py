"""Your controller in a pendulum-hil loop: `connect()` joins the hil-bench run that started this
process (or, with HIL_REMOTE, a bench on another computer over Zenoh), `states()` yields each
state, `send()` answers it with a force (docs/protocol.md)."""

from .link import Link, LinkError, State, connect
from .messages import (
    PATH_EXTERNAL,
    PATH_USER,
    REHEARSAL_SEQ,
    Command,
    ForceMsg,
    StateMsg,
)

__all__ = [
    "Command",
    "ForceMsg",
    "Link",
    "LinkError",
    "PATH_EXTERNAL",
    "PATH_USER",
    "REHEARSAL_SEQ",
    "State",
    "StateMsg",
    "connect",
]
