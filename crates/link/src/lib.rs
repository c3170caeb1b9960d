//! # balloon-link
//!
//! The link endpoints both ends of the project open: the autopilot for its ground-station and
//! simulator links, the simulator (`balloon-sim link --connect URL`) for its link to the
//! autopilot. One source of truth for what `udpin:`, `udpout:`, `tcpin:`, `tcpout:` and
//! `serial:` mean and how their byte streams behave (reconnects, a vanished device or peer
//! reported, not fatal).
//!
//! ## Layout
//! - [`endpoint`]: the endpoint URL grammar ([`Endpoint`]), binding a UDP endpoint, and the
//!   pure peer table of a UDP link.
//! - [`stream`]: the byte-stream transports (`tcpin`, `tcpout`, `serial`) as tokio tasks
//!   ([`stream::StreamIo`]): bytes in and out, connections up and down. Framing is the
//!   user's (MAVLink's own framing and CRC find the frames).
//!
//! No MAVLink here: the crate moves bytes; the autopilot's `src/mav` and the HIL contract
//! (`balloon-hil`) own the messages.

pub mod endpoint;
pub mod stream;

pub use endpoint::Endpoint;
