//! The CAN half of the loop: the ODrive CAN Simple codec (pure), the SocketCAN bus, and the
//! bridge process between the bus and the run's iceoryx2 services.

pub mod assembler;
pub mod bus;
pub mod codec;
pub mod mapping;
pub mod process;
