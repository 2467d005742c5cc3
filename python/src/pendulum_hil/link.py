"""Joining a hil-bench run as its controller: the services named in docs/protocol.md, opened
with the run's iceoryx2 configuration, and the handshake (START, one answer per state, STOP)."""

from __future__ import annotations

import ctypes
import gc
import os
import sys
import time
import tomllib
from dataclasses import dataclass
from typing import Any, Callable, Iterator, Mapping, Optional, Tuple

import iceoryx2 as iox2

from . import messages

# Longest single wait for a state, so that STOP and a vanished hil-bench are noticed, s.
_MAX_WAIT_S = 0.01


class LinkError(RuntimeError):
    """The run cannot be joined, or it broke: the message says what and what to do."""


@dataclass(frozen=True)
class State:
    """One control sample, as the plant sent it."""

    seq: int
    """Control sample k (0 at START's sample 0)."""
    state: Tuple[float, float, float, float]
    """y m, y_dot m/s, theta rad (0 upright), theta_dot rad/s."""
    sampled_ns: int
    """When it was sampled, CLOCK_MONOTONIC ns (time.clock_gettime_ns(time.CLOCK_MONOTONIC))."""
    sent_ns: int
    """When the plant sent it, ns."""
    received_ns: int
    """When this process received it, ns."""
    rehearsal: bool = False
    """The rehearsal state, before START (docs/protocol.md): it comes as sample 0 (seq 0, the
    start state), so that your code takes sample 0's own path once, untimed; its answer is never
    applied. Nothing to do about it: answer it as any other."""


def _lock_memory() -> None:
    """mlockall(MCL_CURRENT | MCL_FUTURE), as controller-proc does with run.lock_memory (it does
    not cross exec, so hil-bench cannot do it for us); a refusal is said once and is not fatal."""
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.mlockall(1 | 2) != 0:
        print(f"pendulum_hil: mlockall refused ({os.strerror(ctypes.get_errno())}); going on without it", file=sys.stderr)


def _now_ns() -> int:
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


def _env(environ: Mapping[str, str], key: str) -> str:
    value = environ.get(key)
    if not value:
        raise LinkError(
            f"{key} is not set: this program joins a hil-bench run, start it with "
            f"`hil-bench run --controller-cmd '...'` (docs/protocol.md, 'Joining a run')"
        )
    return value


class Link:
    """The controller's end of one run: read `config`, iterate `states()`, `send` each answer."""

    def __init__(self, environ: Optional[Mapping[str, str]] = None) -> None:
        env = os.environ if environ is None else environ
        self.run_id: str = _env(env, "HIL_RUN_ID")
        config_path = _env(env, "HIL_CONFIG")
        with open(config_path, "rb") as f:
            self.config: dict[str, Any] = tomllib.load(f)
        """The run's effective configuration (every key of `hil-bench config`), as a dict."""
        self.lockstep: bool = env.get("HIL_LOCKSTEP") == "1"
        """The plant waits for each answer (no deadline): `hil-bench run --lockstep`."""
        self.dt_s: float = float(self.config["mpc"]["dt_s"])
        self._bench_pid = int(env.get("HIL_BENCH_PID", "0"))
        run = self.config["run"]
        self._wait: str = run["wait"]
        self._period_ns = round(self.dt_s * 1e9)
        self._margin_ns = int(run["predictive_margin_us"] * 1e3)
        self._spin_ns = int(run["predictive_spin_us"] * 1e3)
        self._start_ns = 0
        self._answer_msg = messages.ForceMsg()
        self._warm_up_fn: Optional[Callable[[State], float]] = None
        self._next_seq = 0
        self._started = False
        self._stopped = False

        iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
        iox2_config = iox2.config.from_file(iox2.FilePath.new(_env(env, "HIL_IOX2_CONFIG")))
        self._node = (
            iox2.NodeBuilder.new()
            .name(iox2.NodeName.new(f"controller-{self.run_id}"))
            .config(iox2_config)
            .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
            .create(iox2.ServiceType.Ipc)
        )
        state = self._channel("plant", "state", messages.StateMsg)
        force = self._channel("controller", "force", messages.ForceMsg)
        command = self._channel("bench", "command", messages.Command)
        # Buffer of one: the newest state wins, as for controller-proc.
        self._states = state.subscriber_builder().buffer_size(1).create()
        self._commands = command.subscriber_builder().buffer_size(8).create()
        self._forces = force.publisher_builder().create()
        self._state_wakeup = self._event("plant", "state-wakeup").listener_builder().create()
        self._force_wakeup = self._event("controller", "force-wakeup").notifier_builder().create()
        if self.config["run"].get("lock_memory"):
            _lock_memory()
        self._warm_up()

    def _name(self, part: str, channel: str) -> Any:
        return iox2.ServiceName.new(f"hil/{self.run_id}/{part}/{channel}")

    def _channel(self, part: str, channel: str, payload: type) -> Any:
        name = f"hil/{self.run_id}/{part}/{channel}"
        try:
            return self._node.service_builder(self._name(part, channel)).publish_subscribe(payload).open()
        except iox2.PublishSubscribeOpenError as e:
            if "IncompatibleTypes" in repr(e) or "Incompatible" in str(e):
                raise LinkError(
                    f"opening service {name}: it carries another message type than this process's "
                    f"{payload.type_name()} ({ctypes.sizeof(payload)} bytes): this package and hil-bench "
                    f"disagree on the protocol (docs/protocol.md); install the package of the same checkout"
                ) from e
            raise LinkError(f"opening service {name}: {e!r} (is the run {self.run_id} still on?)") from e

    def _event(self, part: str, channel: str) -> Any:
        try:
            return self._node.service_builder(self._name(part, channel)).event().open()
        except iox2.EventOpenError as e:
            raise LinkError(f"opening event hil/{self.run_id}/{part}/{channel}: {e!r}") from e

    def _warm_up(self) -> None:
        """Runs the per-sample code once before START (a receive, a wait, a state read from a
        message, a loan, the answer written), so that sample 0 does not pay for first use."""
        self._dummy_state = messages.StateMsg()
        self._dry_cycle()
        self._loan = self._forces.loan_uninit()
        # Commands are taken, not thrown away: START may be here already.
        self._poll_commands()

    def _dry_cycle(self) -> None:
        """The link's per-sample path on a dummy state (all zeros, seq 0), with the caller's
        `warm_up` on it, its answer loaned and written, not sent."""
        self._states.has_samples()
        self._state_wakeup.try_wait()
        msg = messages.StateMsg.from_address(ctypes.addressof(self._dummy_state))
        state = State(msg.seq, tuple(msg.state), msg.sampled_ns, msg.sent_ns, _now_ns())
        force_n = self._warm_up_fn(state) if self._warm_up_fn is not None else 0.0
        self._forces.loan_uninit().write_payload(self._answer(state, float(force_n), 0, 0, 0))

    def _bench_is_gone(self) -> bool:
        if self._bench_pid <= 0:
            return False
        try:
            os.kill(self._bench_pid, 0)
            return False
        except ProcessLookupError:
            return True
        except PermissionError:
            return False

    def _poll_commands(self) -> None:
        while True:
            sample = self._commands.receive()
            if sample is None:
                return
            command = sample.payload().contents
            if command.kind == messages.START and not self._started:
                self._started = True
                self._start_ns = command.start_ns
            elif command.kind == messages.STOP:
                self._stopped = True

    def _wait_for_start(self) -> Optional[State]:
        """Waits for START (then None) or the rehearsal state, which it returns."""
        # What exists now (the interpreter, numpy, your model) is never collected again: a
        # collection of it would stop a sample for milliseconds.
        gc.collect()
        gc.freeze()
        while not self._started and not self._stopped:
            self._poll_commands()
            rehearsal = self._rehearsal()
            if rehearsal is not None:
                return rehearsal
            if self._bench_is_gone():
                raise LinkError("hil-bench went away before the start")
            time.sleep(0.0002)
        # START means every process is connected: make the connections now, not on sample 0.
        self._forces.update_connections()
        self._states.has_samples()
        return None

    def _rehearsal(self) -> Optional[State]:
        """The rehearsal state, if one has come (before START nothing else does)."""
        while True:
            sample = self._states.receive()
            if sample is None:
                return None
            msg = messages.StateMsg.from_address(sample.payload_ptr)
            if msg.seq == messages.REHEARSAL_SEQ:
                self._forces.update_connections()
                return State(0, tuple(msg.state), msg.sampled_ns, msg.sent_ns, _now_ns(), rehearsal=True)

    def _newest(self) -> Optional[State]:
        """The newest buffered state not answered yet, without waiting (stamped as received the
        moment it is taken)."""
        newest = None
        while True:
            sample = self._states.receive()
            if sample is None:
                break
            received_ns = _now_ns()
            msg = messages.StateMsg.from_address(sample.payload_ptr)
            if self._next_seq <= msg.seq != messages.REHEARSAL_SEQ:
                newest = State(msg.seq, tuple(msg.state), msg.sampled_ns, msg.sent_ns, received_ns)
        return newest

    def _next_state(self) -> Optional[State]:
        """The newest state not answered yet, waiting for it as run.wait says (as controller-proc
        does: "predictive" sleeps until shortly before the state is due, then polls, then blocks;
        "spin" polls; "block" waits on the state's event); None at STOP."""
        spin_until = 0
        if self._wait == "spin":
            spin_until = _now_ns() + int(_MAX_WAIT_S * 1e9)
        elif self._wait == "predictive" and not self.lockstep:
            wake_ns = self._start_ns + self._next_seq * self._period_ns - self._margin_ns
            if self._next_seq == 0:
                # Between START and sample 0 (100 ms) a sleeping process goes cold: measured at
                # 1 kHz, each stage of sample 0 then cost about ten times its later cost and the
                # sample missed its 500 µs deadline in 4 runs of 10. Keep the path running instead.
                while _now_ns() < wake_ns:
                    self._dry_cycle()
            ahead_ns = wake_ns - _now_ns()
            if ahead_ns > 0:
                time.sleep(ahead_ns * 1e-9)
            spin_until = _now_ns() + self._spin_ns
        while True:
            state = self._newest()
            if state is not None:
                return state
            if _now_ns() < spin_until:
                continue
            self._poll_commands()
            if self._stopped:
                return None
            if self._bench_is_gone():
                raise LinkError("hil-bench went away during the run")
            if self._wait == "spin":
                spin_until = _now_ns() + int(_MAX_WAIT_S * 1e9)
                continue
            try:
                self._state_wakeup.timed_wait(iox2.Duration.from_secs_f64(_MAX_WAIT_S))
            except iox2.ListenerWaitError as e:
                # Stopped and continued (SIGSTOP, SIGCONT): the wait ends early; look again.
                if "InterruptSignal" not in repr(e) + str(e):
                    raise

    def states(self, warm_up: Optional[Callable[[State], float]] = None) -> Iterator[State]:
        """Each state as it comes, from sample 0 on, after the rehearsal state (before START, as a
        sample 0 whose `rehearsal` is True: answer it as any other; it is untimed and never
        applied); the iteration ends when hil-bench says STOP.
        A state that came while the last one was being answered replaces older ones (the newest
        wins): answer every state you get, once. `warm_up`, your control law (state in, force
        out), is run on a dummy state over and over between START and sample 0, so that sample 0
        finds it warm; its answers are never sent."""
        self._warm_up_fn = warm_up
        # Before START: the rehearsal state through your own loop, as sample 0, untimed.
        while True:
            rehearsal = self._wait_for_start()
            if rehearsal is None:
                break
            yield rehearsal
        while not self._stopped:
            state = self._next_state()
            if state is None:
                return
            yield state

    def _answer(
        self, state: State, force_n: float, solve_ns: int, path: int, iterations: int
    ) -> messages.ForceMsg:
        """The answer, in the one ForceMsg this link keeps (it is copied into the sample)."""
        a = self._answer_msg
        # The rehearsal came as sample 0; its answer goes back under the rehearsal's own seq.
        seq = messages.REHEARSAL_SEQ if state.rehearsal and state.seq == 0 else state.seq
        a.seq, a.sampled_ns, a.state_sent_ns, a.received_ns = seq, state.sampled_ns, state.sent_ns, state.received_ns
        a.force_n, a.solve_ns, a.path, a.iterations = float(force_n), solve_ns, path, iterations
        a.sent_ns = _now_ns()
        return a

    def send(
        self,
        state: State,
        force_n: float,
        *,
        solve_ns: int = 0,
        path: int = messages.PATH_EXTERNAL,
        iterations: int = 0,
    ) -> None:
        """Answers `state` with `force_n` (N). `solve_ns`: your step's time if you measure it
        (0: the bench counts from receipt to this send); `path`: PATH_EXTERNAL, or your own codes
        from PATH_USER up; `iterations`: your solver's, if any."""
        self._loan.write_payload(self._answer(state, force_n, solve_ns, path, iterations)).send()
        self._force_wakeup.notify()
        if not state.rehearsal:
            self._next_seq = state.seq + 1
        # The next sample is loaned now, off the time-critical path (as controller-proc does).
        self._loan = self._forces.loan_uninit()

    def close(self) -> None:
        """Releases the ports and the node (also done by `with`)."""
        for port in ("_loan", "_states", "_commands", "_forces", "_state_wakeup", "_force_wakeup"):
            p = getattr(self, port, None)
            if p is not None:
                p.delete()
        node = getattr(self, "_node", None)
        if node is not None:
            del self._node

    def __enter__(self) -> "Link":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def connect(
    environ: Optional[Mapping[str, str]] = None,
    remote: Optional[str] = None,
    token: Optional[str] = None,
    tls_root_ca: Optional[str] = None,
) -> Any:
    """Joins the run named in the environment hil-bench gave this process (HIL_RUN_ID,
    HIL_CONFIG, HIL_IOX2_CONFIG, ...): opens its services and connects; then wait in `states()`.
    With `remote` (or HIL_REMOTE in the environment), an endpoint such as tcp/192.168.1.10:7447,
    it joins the bench there over Zenoh instead, presenting `token` (or HIL_TOKEN): a `RemoteLink`
    with the same `config`, `states()` and `send()` (`pip install './python[remote]'`). On a tls/
    endpoint `tls_root_ca` (or HIL_TLS_ROOT_CA) names the authority that signed the bench's
    certificate."""
    env = os.environ if environ is None else environ
    endpoint = remote or env.get("HIL_REMOTE")
    if endpoint:
        from .remote import RemoteLink

        return RemoteLink(
            endpoint, token or env.get("HIL_TOKEN", ""), tls_root_ca=tls_root_ca or env.get("HIL_TLS_ROOT_CA", "")
        )
    return Link(environ)
