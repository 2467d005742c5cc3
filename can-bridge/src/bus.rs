//! A SocketCAN raw socket with receive timeouts and kernel receive timestamps, converted to
//! this host's CLOCK_MONOTONIC so that they compare with every other stamp of a run.

use crate::codec::Frame;
use anyhow::{Context, Result};
use hil_core::fault::Dice;
use hil_core::rt::now_ns;
use socketcan::{CanFrame, CanSocket, EmbeddedFrame, Frame as _, Socket, SocketOptions};
use std::os::fd::AsRawFd;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::UNIX_EPOCH;

/// What came off the bus.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Received {
    /// A data frame: raw id (without flags), 29-bit?, payload.
    Data { id: u32, extended: bool, len: u8, data: [u8; 8] },
    /// A remote-request frame.
    Remote { id: u32 },
    /// An error frame; `bus_off` when the controller went bus-off.
    Error { bus_off: bool },
}

impl Received {
    /// A data frame's (raw id, 29-bit?, payload); a remote or error frame is counted in
    /// `counters` (wrong format; error frames and bus-off) and gives None.
    pub fn data_or_count(&self, counters: &mut hil_core::messages::BusCounters) -> Option<(u32, bool, &[u8])> {
        match self {
            Received::Data { id, extended, len, data } => Some((*id, *extended, &data[..*len as usize])),
            Received::Remote { .. } => {
                counters.wrong_format += 1;
                None
            }
            Received::Error { bus_off } => {
                counters.error_frames += 1;
                counters.bus_off += u64::from(*bus_off);
                None
            }
        }
    }
}

/// One received frame and when it arrived.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Arrival {
    pub frame: Received,
    /// The kernel's receive timestamp (SO_TIMESTAMPNS) on CLOCK_MONOTONIC, ns; the read time when
    /// the socket gave none.
    pub rx_ns: u64,
    /// When the read returned, ns.
    pub read_ns: u64,
}

/// A raw CAN socket bound to one interface.
pub struct Bus {
    socket: CanSocket,
    /// CLOCK_REALTIME - CLOCK_MONOTONIC at open, ns (the kernel stamps frames on the former).
    realtime_offset_ns: i128,
    faults: BusFaults,
}

/// Injected bus faults: shares of frames lost or corrupted, and what was done (lock-free: the
/// receive and send loops share one bus).
#[derive(Default)]
struct BusFaults {
    drop_share: f64,
    corrupt_share: f64,
    dice: AtomicU64,
    dropped_rx: AtomicU64,
    dropped_tx: AtomicU64,
    corrupted: AtomicU64,
}

impl BusFaults {
    /// A number from the shared dice.
    fn next(&self) -> u64 {
        let previous =
            self.dice.fetch_update(Ordering::Relaxed, Ordering::Relaxed, |s| Some(Dice::step(s))).unwrap_or(1);
        Dice::output(Dice::step(previous))
    }

    fn roll(&self, share: f64) -> bool {
        share > 0.0 && Dice::within(self.next(), share)
    }
}

/// What the injected faults did: frames read and thrown away, not written, corrupted.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Injected {
    pub dropped_rx: u64,
    pub dropped_tx: u64,
    pub corrupted: u64,
}

impl Bus {
    /// Opens `interface`, asking for receive timestamps and error frames.
    pub fn open(interface: &str) -> Result<Bus> {
        let socket = CanSocket::open(interface).with_context(|| {
            format!(
                "opening CAN interface {interface:?} (does it exist and is it up? `ip link show {interface}`; \
                 a kernel without CAN support says 'Address family not supported')"
            )
        })?;
        socket.set_recv_timestamp(true).context("asking for CAN receive timestamps")?;
        socket.set_error_filter_accept_all().context("asking for CAN error frames")?;
        let realtime_ns = std::time::SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_nanos() as i128);
        Ok(Bus { socket, realtime_offset_ns: realtime_ns - now_ns() as i128, faults: BusFaults::default() })
    }

    /// Loses `drop_share` of the frames read and of those written, and flips one payload bit in
    /// `corrupt_share` of the frames read (a flaky bus, for fault injection); `seed` fixes the
    /// pattern.
    /// The bus faults among `faults` (can-drop, can-corrupt; the others are not the bus's).
    pub fn with_fault_specs(self, faults: &[hil_core::fault::Fault], seed: u64) -> Bus {
        use hil_core::fault::Fault;
        let (mut drop_share, mut corrupt_share) = (0.0, 0.0);
        for fault in faults {
            match *fault {
                Fault::CanDrop { share } => drop_share = share,
                Fault::CanCorrupt { share } => corrupt_share = share,
                _ => {}
            }
        }
        self.with_faults(drop_share, corrupt_share, seed)
    }

    pub fn with_faults(mut self, drop_share: f64, corrupt_share: f64, seed: u64) -> Bus {
        self.faults.drop_share = drop_share;
        self.faults.corrupt_share = corrupt_share;
        self.faults.dice = AtomicU64::new(seed.max(1));
        self
    }

    /// What the injected faults did so far.
    pub fn injected(&self) -> Injected {
        Injected {
            dropped_rx: self.faults.dropped_rx.load(Ordering::Relaxed),
            dropped_tx: self.faults.dropped_tx.load(Ordering::Relaxed),
            corrupted: self.faults.corrupted.load(Ordering::Relaxed),
        }
    }

    /// Sends a frame; returns when the write was issued, ns (a local receiver's kernel stamp
    /// can precede the write's return: vcan delivers inside the call).
    pub fn send(&self, frame: &Frame) -> Result<u64> {
        let id = socketcan::StandardId::new(frame.id).context("identifier beyond 11 bits")?;
        let can_frame = CanFrame::new(id, frame.payload()).context("payload longer than 8 bytes")?;
        let sent_ns = now_ns();
        if self.faults.roll(self.faults.drop_share) {
            self.faults.dropped_tx.fetch_add(1, Ordering::Relaxed);
            return Ok(sent_ns);
        }
        self.socket.write_frame(&can_frame).context("writing a CAN frame")?;
        Ok(sent_ns)
    }

    /// The next frame, waiting until CLOCK_MONOTONIC reaches `deadline_ns`; None then.
    pub fn receive_until(&self, deadline_ns: u64) -> Result<Option<Arrival>> {
        loop {
            let now = now_ns();
            if !self.readable_within(deadline_ns.saturating_sub(now))? {
                if now_ns() >= deadline_ns {
                    return Ok(None);
                }
                continue;
            }
            let (frame, stamps) = match self.socket.read_frame_with_timestamps() {
                Ok(read) => read,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) => return Err(e).context("reading a CAN frame"),
            };
            let read_ns = now_ns();
            let rx_ns = stamps
                .socket
                .and_then(|t| t.duration_since(UNIX_EPOCH).ok())
                .map(|d| (d.as_nanos() as i128 - self.realtime_offset_ns).clamp(0, read_ns as i128) as u64)
                .unwrap_or(read_ns);
            let frame = match frame {
                CanFrame::Data(f) => {
                    if self.faults.roll(self.faults.drop_share) {
                        self.faults.dropped_rx.fetch_add(1, Ordering::Relaxed);
                        continue;
                    }
                    let mut data = [0u8; 8];
                    let len = f.data().len();
                    data[..len].copy_from_slice(f.data());
                    if len > 0 && self.faults.roll(self.faults.corrupt_share) {
                        let bit = (self.faults.next() % (len as u64 * 8)) as usize;
                        data[bit / 8] ^= 1 << (bit % 8);
                        self.faults.corrupted.fetch_add(1, Ordering::Relaxed);
                    }
                    Received::Data { id: f.raw_id(), extended: f.is_extended(), len: len as u8, data }
                }
                CanFrame::Remote(f) => Received::Remote { id: f.raw_id() },
                CanFrame::Error(f) => {
                    Received::Error { bus_off: matches!(f.into_error(), socketcan::CanError::BusOff) }
                }
            };
            return Ok(Some(Arrival { frame, rx_ns, read_ns }));
        }
    }

    /// poll(2) for input for at most `timeout_ns`.
    fn readable_within(&self, timeout_ns: u64) -> Result<bool> {
        let mut fd = libc::pollfd { fd: self.socket.as_raw_fd(), events: libc::POLLIN, revents: 0 };
        let timeout = libc::timespec {
            tv_sec: (timeout_ns / 1_000_000_000) as libc::time_t,
            tv_nsec: (timeout_ns % 1_000_000_000) as libc::c_long,
        };
        // SAFETY: one valid pollfd, a valid timespec, no signal mask.
        let r = unsafe { libc::ppoll(&mut fd, 1, &timeout, std::ptr::null()) };
        if r < 0 {
            let e = std::io::Error::last_os_error();
            if e.kind() == std::io::ErrorKind::Interrupted {
                return Ok(false);
            }
            return Err(e).context("waiting for a CAN frame");
        }
        Ok(r > 0)
    }
}
