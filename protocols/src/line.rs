//! Asynchronous serial line framing and byte-time arithmetic: the one owner of "how long a
//! byte takes on the wire" (the drivers stamp reads with it, the pipeline back-computes a
//! frame's start with it).
//!
//! An asynchronous serial character is one start bit, 5–8 data bits, an optional parity bit and
//! one or two stop bits. At `baud` bits per second one character occupies
//! `bits_per_char / baud` seconds on the wire — its *byte time*. The host only learns about a
//! byte once its stop bit has been received, so a frame of `len` bytes whose last byte was read
//! at `rx_end_ns` began `len × byte_time` earlier (assuming the device sent it back to back,
//! which is how POS units and GNSS receivers emit a log).
//!
//! Products are computed exactly in integer arithmetic (`len × bits × 1e9 / baud`, rounded once),
//! so long frames do not accumulate the rounding of a per-byte nanosecond figure.

use serde::{Deserialize, Serialize};

/// Parity bit setting.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Parity {
    /// No parity bit.
    #[default]
    None,
    /// Odd parity (one extra bit).
    Odd,
    /// Even parity (one extra bit).
    Even,
}

/// Character framing: data bits, parity, stop bits (e.g. 8N1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Framing {
    /// Data bits per character, 5..=8.
    pub data_bits: u8,
    /// Parity bit.
    pub parity: Parity,
    /// Stop bits, 1 or 2.
    pub stop_bits: u8,
}

impl Default for Framing {
    fn default() -> Self {
        Self::EIGHT_N_ONE
    }
}

impl Framing {
    /// 8 data bits, no parity, 1 stop bit.
    pub const EIGHT_N_ONE: Self = Self { data_bits: 8, parity: Parity::None, stop_bits: 1 };

    /// Bits on the wire per character: start + data + parity + stop.
    pub fn bits_per_char(&self) -> u32 {
        let parity = if self.parity == Parity::None { 0 } else { 1 };
        1 + u32::from(self.data_bits) + parity + u32::from(self.stop_bits)
    }

    /// Whether the framing is one a UART can do (5–8 data bits, 1–2 stop bits).
    pub fn is_valid(&self) -> bool {
        (5..=8).contains(&self.data_bits) && (1..=2).contains(&self.stop_bits)
    }
}

/// Time one character occupies on the wire, ns (rounded to the nearest ns).
///
/// `baud` of 0 gives 0 (no meaningful line rate, e.g. a pty).
pub fn byte_time_ns(baud: u32, framing: Framing) -> i64 {
    LineTiming::new(baud, framing).duration_ns(1)
}

/// Byte-time arithmetic for one configured line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LineTiming {
    baud: u32,
    framing: Framing,
}

impl LineTiming {
    /// Timing of a line at `baud` with `framing`.
    pub fn new(baud: u32, framing: Framing) -> Self {
        Self { baud, framing }
    }

    /// The configured baud rate.
    pub fn baud(&self) -> u32 {
        self.baud
    }

    /// Time `bytes` characters occupy on the wire, ns, computed exactly and rounded once.
    pub fn duration_ns(&self, bytes: usize) -> i64 {
        if self.baud == 0 {
            return 0;
        }
        let bits = bytes as i128 * i128::from(self.framing.bits_per_char());
        let baud = i128::from(self.baud);
        ((bits * 1_000_000_000 + baud / 2) / baud) as i64
    }

    /// Start of a frame (leading edge of its first start bit), ns, from the time its last byte
    /// was received (`rx_end_ns`) and its length in bytes.
    pub fn frame_start_ns(&self, rx_end_ns: i64, frame_len: usize) -> i64 {
        rx_end_ns - self.duration_ns(frame_len)
    }

    /// Reception time of byte `index` of a read of `chunk_len` bytes stamped at `chunk_rx_ns`.
    ///
    /// The stamp belongs to the chunk's last byte; earlier bytes of the chunk arrived one byte
    /// time apart before it.
    pub fn byte_end_ns(&self, chunk_rx_ns: i64, chunk_len: usize, index: usize) -> i64 {
        let after = chunk_len.saturating_sub(index + 1);
        chunk_rx_ns - self.duration_ns(after)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SEVEN_E_ONE: Framing = Framing { data_bits: 7, parity: Parity::Even, stop_bits: 1 };
    const EIGHT_E_TWO: Framing = Framing { data_bits: 8, parity: Parity::Even, stop_bits: 2 };

    // Expected values computed by hand: bits × 1e9 / baud.
    #[test]
    fn bits_per_char() {
        assert_eq!(Framing::EIGHT_N_ONE.bits_per_char(), 10);
        assert_eq!(SEVEN_E_ONE.bits_per_char(), 10);
        assert_eq!(EIGHT_E_TWO.bits_per_char(), 12);
        assert!(!Framing { data_bits: 9, ..Framing::EIGHT_N_ONE }.is_valid());
    }

    #[test]
    fn byte_times() {
        // 10 bits / 115200 baud = 86 805.55… ns
        assert_eq!(byte_time_ns(115_200, Framing::EIGHT_N_ONE), 86_806);
        // 10 bits / 9600 = 1 041 666.67 ns
        assert_eq!(byte_time_ns(9_600, SEVEN_E_ONE), 1_041_667);
        // 12 bits / 9600 = 1.25 ms exactly
        assert_eq!(byte_time_ns(9_600, EIGHT_E_TWO), 1_250_000);
        // 10 bits / 460800 = 21 701.39 ns
        assert_eq!(byte_time_ns(460_800, Framing::EIGHT_N_ONE), 21_701);
        assert_eq!(byte_time_ns(0, Framing::EIGHT_N_ONE), 0);
    }

    #[test]
    fn frame_start_is_exact_not_accumulated() {
        let t = LineTiming::new(230_400, Framing::EIGHT_N_ONE);
        // 100 bytes × 10 bits / 230400 = 4.340 277 7… ms; 100 × rounded byte time would be 4 340 300
        assert_eq!(t.frame_start_ns(10_000_000_000, 100), 10_000_000_000 - 4_340_278);
        // 104-byte INSPVAS-size frame at 115200 8N1 = 9.027 777… ms
        let t = LineTiming::new(115_200, Framing::EIGHT_N_ONE);
        assert_eq!(t.frame_start_ns(1_000_000_000, 104), 1_000_000_000 - 9_027_778);
    }

    #[test]
    fn bytes_inside_a_chunk() {
        let t = LineTiming::new(9_600, EIGHT_E_TWO); // 1.25 ms per byte
        assert_eq!(t.byte_end_ns(100_000_000, 4, 3), 100_000_000);
        assert_eq!(t.byte_end_ns(100_000_000, 4, 0), 100_000_000 - 3_750_000);
        assert_eq!(t.byte_end_ns(100_000_000, 4, 9), 100_000_000); // out of range clamps
    }
}
