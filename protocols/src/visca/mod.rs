//! Sony VISCA: the camera-block protocol that reads the zoom lens back (zoom and focus
//! position) and drives it, over RS-232/422 or over IP (UDP 52381).
//!
//! * [`message`]: one packet, header through `FF`, typed both ways ([`decode`],
//!   [`Message::encode`]);
//! * [`framer`]: the serial byte-stream framer ([`Framer`]), with its state machine;
//! * [`ip`]: VISCA over IP, the 8-byte datagram header, control messages and sequence numbers.
//!
//! # The packet
//!
//! ```text
//!  header        message (1–14 bytes, never FF)      terminator
//!  1 s s s  r r r r                                    FF
//! ```
//!
//! The header holds the sender's address (`sss`, 0 = controller) and the receiver's (`rrrr`,
//! 8 = broadcast): `8x` is the controller's request to camera x (1–7), `88` a broadcast, `z0`
//! (z = address + 8, 9–F) a camera's reply to the controller. A packet is at most 16 bytes.
//! Commands are `8x 01 …`, inquiries `8x 09 …`; a camera answers a command with ACK
//! `z0 4y FF` (accepted into socket y) and later completion `z0 5y FF`, an inquiry with
//! `z0 50 <data> FF`, and either with an error `z0 6y ee FF`: `01` message length, `02` syntax,
//! `03` command buffer full, `04` cancelled, `05` no socket, `41` not executable
//! ([`ErrorKind`]). Positions are 16-bit values sent one nibble per byte, `0p 0q 0r 0s`,
//! most significant first.
//!
//! Typed here ([`Command`], [`Inquiry`], [`Answer`]): `AddressSet` and `IF_Clear` broadcasts,
//! `CommandCancel`, `CAM_Power`, `CAM_Zoom` stop / tele / wide (standard and variable speed
//! 0–7) / direct, `CAM_Focus` stop / far / near (standard and variable) / direct / auto /
//! manual / auto-manual toggle / one-push / infinity, `CAM_ZoomFocus` direct, and the power,
//! zoom position, focus position, focus mode and version inquiries. Any other well-formed
//! packet decodes to `Other` with its bytes; a packet of a typed set with undefined
//! parameters is an error.
//!
//! # Sources (facts only)
//!
//! * Sony, *FCB-EV7520 / FCB-CV7520 Technical Manual* (C-216-100-11), "Command List":
//!   "VISCA Camera-Issued Messages" (ACK `z0 4y FF`, completion `z0 5y FF`, the error
//!   messages and `z0 38 FF` network change; z = device address + 8) and "VISCA Device Setting
//!   Command" (`AddressSet 88 30 01 FF`, `IF_Clear 8x 01 00 01 FF` / `88 01 00 01 FF` with
//!   reply `z0 50 FF`, `CAM_VersionInq 8x 09 00 02 FF` → `y0 50 GG GG HH HH JJ JJ KK FF`:
//!   vendor 0020 Sony, model 046F FCB-EV7520, ROM revision, maximum socket 02).
//! * Sony, *FCB-PV10 Technical Manual*, "Command List (1/4)": the `CAM_Power`, `CAM_Zoom`
//!   (stop 00, tele 02, wide 03, tele 2p, wide 3p with p = 0 low to 7 high, direct
//!   `47 0p 0q 0r 0s`), `CAM_Focus` (stop 00, far 02, near 03, far 2p, near 3p, direct
//!   `48 0p 0q 0r 0s`, auto `38 02`, manual `38 03`, auto/manual `38 10`, one push trigger
//!   `18 01`, infinity `18 02`) and `CommandCancel 8x 2p FF` packets.
//! * Sony, *FCB-EX1010 Technical Manual*, "Lens control": zoom position 0000 (wide end) to
//!   4000 (optical tele end) to 7AC0 (digital tele end, ×12 combine mode); focus position 1000
//!   (far end, over infinity) to C000 (near end, 1 cm).
//! * Sony, *SRG-300H Technical Manual*, "Command List" and "VISCA over IP": the 8-byte header
//!   (payload type, payload length 1–16, sequence number; big-endian), the six payload types,
//!   the control commands RESET `01` and ERROR `0F 01` / `0F 02`, the control reply ACK `01`;
//!   replies locked to z = 9 on IP.
//! * The zoom-focus direct packet `8x 01 04 47 0p 0q 0r 0s 0t 0u 0v 0w FF` (pqrs zoom, tuvw
//!   focus): Tandberg *PrecisionHD 1080p Camera User Guide* (D14245.04), "PTZF – movement
//!   commands" (`ZoomFocus_Direct`), and the VISCA table of the Minrray UV950A manual; not
//!   found in a Sony manual during this work.
//!
//! The bytes are checked against two independent clients from PyPI, `visca-over-ip` and
//! `pyvisca` (`protocols/tests/visca_pylibs.rs`).

pub mod error;
pub mod framer;
pub mod ip;
pub mod message;

pub use error::{DecodeError, IpError};
pub use framer::{Event, Framer, FramerStats, Rejection};
pub use message::{
    Address, Answer, Body, Command, ErrorKind, FocusMode, Inquiry, MAX_PACKET_LEN, Message, Packet,
    Recipient, Reply, ReplyBody, Request, RequestBody, Socket, Speed, TERMINATOR, Version, decode,
    nibbles,
};
