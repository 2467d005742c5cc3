"""Joining a hil-bench run from another computer, over Zenoh (`pip install './python[remote]'`):
the keys and layouts of docs/protocol.md ("Over Zenoh"), with the same `states()` and `send()`
as the shared-memory `Link`. Stamps of this host's clock never meet the bench's: the answer
carries when this side took the state and put the force (t2, t3), the bench subtracts only those
from each other."""

from __future__ import annotations

import secrets
import struct
import threading
import time
import tomllib
from typing import Any, Callable, Iterator, Optional

from . import messages
from .link import LinkError, State

try:
    import zenoh
except ImportError as e:  # pragma: no cover - said to the user
    raise LinkError(
        "HIL_REMOTE (or connect(remote=...)) joins a bench over Zenoh, which needs eclipse-zenoh: "
        "pip install './python[remote]'"
    ) from e

JOIN_KEY = "hil/join"
JOIN_TYPE = "pendulum_hil::Join/v1"
STATE_TYPE = "pendulum_hil::StateMsg/v1"
FORCE_TYPE = "pendulum_hil::RemoteForce/v1"
COMMAND_TYPE = "pendulum_hil::RemoteCommand/v1"
# Little-endian, as docs/protocol.md lays them out.
_STATE = struct.Struct("<QQQ4d")  # seq, sampled_ns, sent_ns (bench clock), state
_FORCE = struct.Struct("<QdQIIQQ")  # seq, force_n, step_ns, path, iterations, t2, t3 (this clock)
_COMMAND = struct.Struct("<IIqQ")  # kind, padding, after_ns, number


def _now_ns() -> int:
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


def _json5_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _encoding(type_name: str) -> Any:
    return zenoh.Encoding.APPLICATION_OCTET_STREAM.with_schema(type_name)


class RemoteLink:
    """The controller's end of a run on another computer: `config`, `states()`, `send()`."""

    def __init__(self, endpoint: str, token: str, timeout_s: float = 20.0, tls_root_ca: str = "") -> None:
        if not token:
            raise LinkError("HIL_TOKEN is not set: the token `hil-bench run --controller remote` printed")
        if tls_root_ca and not endpoint.startswith("tls/"):
            raise LinkError(f"HIL_TLS_ROOT_CA is set but {endpoint} is not a tls/ endpoint: it would not be encrypted")
        self.endpoint = endpoint
        config = zenoh.Config()
        for key, value in (
            ("mode", '"peer"'),
            ("connect/endpoints", f'["{endpoint}"]'),
            ("listen/endpoints", "[]"),
            ("scouting/multicast/enabled", "false"),
            ("scouting/gossip/enabled", "false"),
            # As remote-link's sessions (both ends of a link must agree): each put written by
            # the thread that puts it, QoS off.
            ("transport/unicast/lowlatency", "true"),
            ("transport/unicast/qos/enabled", "false"),
            # No shared memory: the bench's end has none (its zenoh is built without it), and a
            # session with it leaves /dev/shm/<n>.zenoh behind when its process is killed.
            ("transport/shared_memory/enabled", "false"),
        ):
            config.insert_json5(key, value)
        if tls_root_ca:
            # The authority that signed the bench's certificate (remote.tls_certificate there).
            with open(tls_root_ca, "rb"):
                pass  # a missing file said here, by name, not as Zenoh's handshake failure
            config.insert_json5("transport/link/tls/root_ca_certificate", _json5_string(tls_root_ca))
        self._session = zenoh.open(config)
        text = self._join(token, timeout_s)
        lines = text.split("\n", 3)
        if lines[0] != JOIN_TYPE or len(lines) < 4:
            raise LinkError(f"the bench answered the join with {lines[0]!r}, not {JOIN_TYPE}: another build of pendulum-hil")
        self.run_id: str = lines[1]
        self.lockstep: bool = lines[2] == "lockstep"
        """The plant waits for each answer (`hil-bench run --lockstep`)."""
        self.config: dict[str, Any] = tomllib.loads(lines[3])
        """The run's effective configuration, as the bench has it."""
        self.dt_s: float = float(self.config["mpc"]["dt_s"])
        self._state_type = _encoding(STATE_TYPE)
        self._command_type = _encoding(COMMAND_TYPE)
        self._lock = threading.Condition()
        self._newest: Optional[State] = None
        self._next_seq = 0
        self._last_command = 0
        self._started = False
        self._stopped = False
        self.end_code: Optional[int] = None
        """At the bench's STOP, how its run ended: messages.END_COMPLETED (0) when it reached its
        planned end, another END_ code when the bench ended it early; None before STOP."""
        self._bench_gone = False
        self._refused: Optional[str] = None
        key = f"hil/{self.run_id}"
        self._forces = self._session.declare_publisher(
            f"{key}/controller/force",
            encoding=_encoding(FORCE_TYPE),
            congestion_control=zenoh.CongestionControl.DROP,
            priority=zenoh.Priority.REAL_TIME,
            express=True,
        )
        self._subscribers = [
            self._session.declare_subscriber(f"{key}/plant/state", self._on_state),
            self._session.declare_subscriber(f"{key}/bench/command", self._on_command),
            self._session.liveliness().declare_subscriber(f"{key}/bench/alive", self._on_bench),
        ]
        self._alive = self._session.liveliness().declare_token(f"{key}/target/alive")

    def _join(self, token: str, timeout_s: float) -> str:
        until = time.monotonic() + timeout_s
        # Who asks, the same in every try: the bench answers one target (and it again if an
        # answer was lost).
        target_id = secrets.token_hex(8)
        while True:
            # Up to 5 s for the answer (a slow bench may take seconds); Zenoh answers a query that
            # timed out with an error reply "Timeout": then ask again.
            wait_s = min(max(until - time.monotonic(), 0.2), 5.0)
            for reply in self._session.get(f"{JOIN_KEY}?token={token};id={target_id}", timeout=wait_s):
                if reply.ok is not None:
                    return reply.ok.payload.to_bytes().decode()
                why = reply.err.payload.to_string()
                if why == "Timeout":
                    break
                raise LinkError(f"the bench on {self.endpoint} refused to let this target join: {why}")
            if time.monotonic() >= until:
                raise LinkError(
                    f"no bench answered on {self.endpoint} within {timeout_s} s (is `hil-bench run --controller remote "
                    f"--listen {self.endpoint}` running, and the port open?)"
                )
            time.sleep(0.2)

    # Zenoh's threads: keep these short.
    def _on_state(self, sample: Any) -> None:
        taken_ns = _now_ns()
        payload = sample.payload.to_bytes()
        if sample.encoding != self._state_type or len(payload) != _STATE.size:
            self._refused = f"a state of encoding {sample.encoding} and {len(payload)} bytes (expected {STATE_TYPE}, {_STATE.size})"
            return
        seq, _sampled, _sent, *state = _STATE.unpack(payload)
        with self._lock:
            rehearsal = seq == messages.REHEARSAL_SEQ
            if rehearsal or seq >= self._next_seq:
                # On this host's clock: "sampled", "sent" and "received" when it came.
                self._newest = State(0 if rehearsal else seq, tuple(state), taken_ns, taken_ns, taken_ns, rehearsal=rehearsal)
                self._lock.notify()

    def _on_command(self, sample: Any) -> None:
        payload = sample.payload.to_bytes()
        if sample.encoding != self._command_type or len(payload) != _COMMAND.size:
            return
        kind, _pad, after_ns, number = _COMMAND.unpack(payload)
        with self._lock:
            if number <= self._last_command:
                return
            self._last_command = number
            if kind == messages.START:
                self._started = True
            elif kind == messages.STOP:
                self._stopped = True
                self.end_code = after_ns
            self._lock.notify()

    def _on_bench(self, sample: Any) -> None:
        if sample.kind == zenoh.SampleKind.DELETE:
            with self._lock:
                self._bench_gone = True
                self._lock.notify()

    def _take(self, rehearsal: bool) -> Optional[State]:
        """The newest state (the rehearsal's before START, a sample's after), or None at STOP."""
        with self._lock:
            while True:
                s = self._newest
                if s is not None and s.rehearsal == rehearsal:
                    self._newest = None
                    return s
                if self._stopped or (rehearsal and self._started):
                    return None
                if self._bench_gone:
                    raise LinkError(f"the bench on {self.endpoint} went away during the run")
                if self._refused:
                    raise LinkError(f"refused {self._refused}: the two hosts run different builds of pendulum-hil")
                self._lock.wait(0.01)

    def states(self, warm_up: Optional[Callable[[State], float]] = None) -> Iterator[State]:
        """Each state as it comes (the rehearsal first, as sample 0 with `rehearsal` True), until
        the bench's STOP; answer each with `send`. `warm_up` is accepted as `Link.states` takes
        it (a remote loop pays the network anyway; it is not run)."""
        del warm_up
        while not self._started and not self._stopped:
            s = self._take(rehearsal=True)
            if s is not None:
                yield s
        while True:
            s = self._take(rehearsal=False)
            if s is None:
                return
            yield s

    def send(
        self,
        state: State,
        force_n: float,
        *,
        solve_ns: int = 0,
        path: int = messages.PATH_EXTERNAL,
        iterations: int = 0,
    ) -> None:
        """Answers `state` with `force_n` (N); `solve_ns` your step (0: from receipt to this send)."""
        seq = messages.REHEARSAL_SEQ if state.rehearsal else state.seq
        sent_ns = _now_ns()
        step_ns = solve_ns if solve_ns > 0 else sent_ns - state.received_ns
        self._forces.put(_FORCE.pack(seq, float(force_n), step_ns, path, iterations, state.received_ns, sent_ns))
        if not state.rehearsal:
            with self._lock:
                self._next_seq = state.seq + 1

    def close(self) -> None:
        """Leaves the run (the bench sees the target go) and closes the session."""
        session = getattr(self, "_session", None)
        if session is not None and not session.is_closed():
            session.close()

    def __enter__(self) -> "RemoteLink":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
