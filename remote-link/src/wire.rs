//! The messages on the Zenoh keys, little-endian, fixed size: the layouts of docs/protocol.md
//! ("Over Zenoh"). Each key's samples carry their type name as the encoding's schema
//! (`application/octet-stream;pendulum_hil::StateMsg/v1`); a sample of another type is refused
//! by name.

/// A state on `hil/<run>/plant/state` (bench -> target): 56 bytes.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct WireState {
    /// Control sample k (u64::MAX: the rehearsal state).
    pub seq: u64,
    /// When the plant sampled it, ns, bench clock (for the target's information only).
    pub sampled_ns: u64,
    /// When the bench's link put it on the network (t1), ns, bench clock.
    pub sent_ns: u64,
    /// [y m, y_dot m/s, theta rad, theta_dot rad/s].
    pub state: [f64; 4],
}

/// A force on `hil/<run>/controller/force` (target -> bench): 48 bytes.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct WireForce {
    /// The sample k this force answers.
    pub seq: u64,
    /// Force to apply, N.
    pub force_n: f64,
    /// The controller's own step, ns (a duration: clock-free).
    pub step_ns: u64,
    /// How the force was computed (ForceMsg's path code).
    pub path: u32,
    /// Solver iterations of the step.
    pub iterations: u32,
    /// When the target's side took the state off the network (t2), ns, target clock.
    pub target_received_ns: u64,
    /// When the target's side put this force on the network (t3), ns, target clock.
    pub target_sent_ns: u64,
}

/// A command on `hil/<run>/bench/command` (bench -> target): 24 bytes.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct WireCommand {
    /// The Command kinds of docs/protocol.md (1 START, 2 SAFE, 3 STOP, 4 REHEARSE), and the
    /// link's own [`WireCommand::SIGNAL`].
    pub kind: u32,
    /// START: sample 0 comes this long after the command was put, ns (the target adds it to its
    /// own clock: the two clocks are never compared). SIGNAL: the signal's number. STOP: how the
    /// run ended at the bench (hil_core's `Command::END_` codes; 0 completed).
    pub after_ns: i64,
    /// The command's number, from 1 (a command repeated is one command).
    pub number: u64,
}

impl WireCommand {
    /// Fault injection: signal `after_ns` (SIGKILL, SIGSTOP, SIGCONT) to the target's controller.
    pub const SIGNAL: u32 = 20;
}

/// Fixed-size little-endian layout of one message.
pub trait Wire: Sized {
    /// The type name sent as the encoding's schema.
    const TYPE_NAME: &'static str;
    const SIZE: usize;
    fn write(&self, out: &mut [u8]);
    /// None when `bytes` is not exactly [`Wire::SIZE`] long.
    fn read(bytes: &[u8]) -> Option<Self>;
}

struct Writer<'a> {
    out: &'a mut [u8],
    at: usize,
}

impl Writer<'_> {
    fn u64(&mut self, v: u64) {
        self.out[self.at..self.at + 8].copy_from_slice(&v.to_le_bytes());
        self.at += 8;
    }
    fn u32(&mut self, v: u32) {
        self.out[self.at..self.at + 4].copy_from_slice(&v.to_le_bytes());
        self.at += 4;
    }
    fn f64(&mut self, v: f64) {
        self.u64(v.to_bits());
    }
}

struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn u64(&mut self) -> u64 {
        let v = u64::from_le_bytes(self.bytes[self.at..self.at + 8].try_into().expect("8 bytes"));
        self.at += 8;
        v
    }
    fn u32(&mut self) -> u32 {
        let v = u32::from_le_bytes(self.bytes[self.at..self.at + 4].try_into().expect("4 bytes"));
        self.at += 4;
        v
    }
    fn f64(&mut self) -> f64 {
        f64::from_bits(self.u64())
    }
}

impl Wire for WireState {
    const TYPE_NAME: &'static str = "pendulum_hil::StateMsg/v1";
    const SIZE: usize = 56;
    fn write(&self, out: &mut [u8]) {
        let mut w = Writer { out, at: 0 };
        w.u64(self.seq);
        w.u64(self.sampled_ns);
        w.u64(self.sent_ns);
        self.state.iter().for_each(|&x| w.f64(x));
    }
    fn read(bytes: &[u8]) -> Option<Self> {
        (bytes.len() == Self::SIZE).then(|| {
            let mut r = Reader { bytes, at: 0 };
            WireState {
                seq: r.u64(),
                sampled_ns: r.u64(),
                sent_ns: r.u64(),
                state: [r.f64(), r.f64(), r.f64(), r.f64()],
            }
        })
    }
}

impl Wire for WireForce {
    const TYPE_NAME: &'static str = "pendulum_hil::RemoteForce/v1";
    const SIZE: usize = 48;
    fn write(&self, out: &mut [u8]) {
        let mut w = Writer { out, at: 0 };
        w.u64(self.seq);
        w.f64(self.force_n);
        w.u64(self.step_ns);
        w.u32(self.path);
        w.u32(self.iterations);
        w.u64(self.target_received_ns);
        w.u64(self.target_sent_ns);
    }
    fn read(bytes: &[u8]) -> Option<Self> {
        (bytes.len() == Self::SIZE).then(|| {
            let mut r = Reader { bytes, at: 0 };
            WireForce {
                seq: r.u64(),
                force_n: r.f64(),
                step_ns: r.u64(),
                path: r.u32(),
                iterations: r.u32(),
                target_received_ns: r.u64(),
                target_sent_ns: r.u64(),
            }
        })
    }
}

impl Wire for WireCommand {
    const TYPE_NAME: &'static str = "pendulum_hil::RemoteCommand/v1";
    const SIZE: usize = 24;
    fn write(&self, out: &mut [u8]) {
        let mut w = Writer { out, at: 0 };
        w.u32(self.kind);
        w.u32(0);
        w.u64(self.after_ns as u64);
        w.u64(self.number);
    }
    fn read(bytes: &[u8]) -> Option<Self> {
        (bytes.len() == Self::SIZE).then(|| {
            let mut r = Reader { bytes, at: 0 };
            let kind = r.u32();
            let _padding = r.u32();
            WireCommand { kind, after_ns: r.u64() as i64, number: r.u64() }
        })
    }
}

/// A message as bytes, on the stack.
pub fn encode<T: Wire, const N: usize>(message: &T) -> [u8; N] {
    debug_assert_eq!(N, T::SIZE);
    let mut out = [0u8; N];
    message.write(&mut out);
    out
}

/// The join reply's text (`hil/<...>/join`): the type name, the bench's run id, `lockstep` or
/// `realtime`, then the run's configuration as TOML.
pub const JOIN_TYPE_NAME: &str = "pendulum_hil::Join/v1";

/// Why a sample was refused.
#[derive(Debug, PartialEq)]
pub enum Refused {
    /// Another type name than the key's (another build, or another program on the key).
    WrongType { expected: &'static str, got: String },
    /// The right name, the wrong length.
    WrongLength { type_name: &'static str, expected: usize, got: usize },
}

impl std::fmt::Display for Refused {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Refused::WrongType { expected, got } => write!(
                f,
                "a sample of type {got:?} where {expected} was expected: the two sides come from different builds \
                 of pendulum-hil (or another program publishes on the key)"
            ),
            Refused::WrongLength { type_name, expected, got } => {
                write!(f, "a {type_name} of {got} bytes, not {expected}")
            }
        }
    }
}

/// `bytes`, sent with `schema`, as a `T`.
pub fn decode<T: Wire>(schema: Option<&[u8]>, bytes: &[u8]) -> Result<T, Refused> {
    match schema {
        Some(s) if s == T::TYPE_NAME.as_bytes() => {}
        s => {
            return Err(Refused::WrongType {
                expected: T::TYPE_NAME,
                got: s.map_or("none".into(), |s| String::from_utf8_lossy(s).into_owned()),
            });
        }
    }
    read::<T>(bytes)
}

/// `bytes` as a `T` (its type already checked).
pub fn read<T: Wire>(bytes: &[u8]) -> Result<T, Refused> {
    T::read(bytes).ok_or(Refused::WrongLength { type_name: T::TYPE_NAME, expected: T::SIZE, got: bytes.len() })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_message_reads_back_as_written_at_its_documented_size() {
        let state = WireState { seq: 7, sampled_ns: 1, sent_ns: 2, state: [0.1, -0.2, 0.3, f64::MIN_POSITIVE] };
        let bytes: [u8; 56] = encode(&state);
        assert_eq!(&bytes[..8], &7u64.to_le_bytes(), "little-endian seq first");
        assert_eq!(decode::<WireState>(Some(WireState::TYPE_NAME.as_bytes()), &bytes), Ok(state));
        let force = WireForce {
            seq: u64::MAX,
            force_n: -3.5,
            step_ns: 12,
            path: 6,
            iterations: 4,
            target_received_ns: 9,
            target_sent_ns: 10,
        };
        let bytes: [u8; 48] = encode(&force);
        assert_eq!(decode::<WireForce>(Some(WireForce::TYPE_NAME.as_bytes()), &bytes), Ok(force));
        let command = WireCommand { kind: 1, after_ns: -5, number: 3 };
        let bytes: [u8; 24] = encode(&command);
        assert_eq!(decode::<WireCommand>(Some(WireCommand::TYPE_NAME.as_bytes()), &bytes), Ok(command));
    }

    #[test]
    fn another_type_or_length_is_refused_by_name() {
        let bytes = [0u8; 56];
        let refused = decode::<WireState>(Some(b"pendulum_hil::StateMsg/v2"), &bytes).unwrap_err();
        assert!(refused.to_string().contains("pendulum_hil::StateMsg/v2"), "{refused}");
        assert!(refused.to_string().contains("pendulum_hil::StateMsg/v1"), "{refused}");
        assert!(matches!(decode::<WireState>(None, &bytes), Err(Refused::WrongType { .. })));
        let short = decode::<WireState>(Some(WireState::TYPE_NAME.as_bytes()), &bytes[..40]).unwrap_err();
        assert_eq!(short, Refused::WrongLength { type_name: WireState::TYPE_NAME, expected: 56, got: 40 });
    }
}
