//! MISB ST 1010 Standard Deviation and Correlation Coefficient Floating Length Pack (SDCC-FLP):
//! the covariance of `n` items of an invoking local set (ST 1107 tag 32, which applies to the
//! `n` items just before it) as `n` standard deviations and the `n(n−1)/2` correlation
//! coefficients of the upper triangle, row by row (ρ₁₂, ρ₁₃, …, ρ₁ₙ, ρ₂₃, …).
//!
//! Layout of the value:
//!
//! | field | encoding |
//! |---|---|
//! | matrix size `n` | BER-OID |
//! | parse control | BER-OID: one byte (short form) or two (long form), below |
//! | sparse bit vector | only when *sparse*: ⌈n(n−1)/2 / 8⌉ bytes, MSB first; a 0 bit = that ρ is 0 and not sent |
//! | standard deviations | `n` values of the σ length (none when it is 0) |
//! | correlation coefficients | the upper triangle (or its non-zero entries when sparse), each of the ρ length |
//!
//! Parse control, short form (value < 128): bits 6–4 σ length (bytes), bit 3 sparse, bits 2–0
//! ρ length; σ then is in the invoking set's default form and ρ is IMAPB over [−1, 1]. Long
//! form (two BER-OID bytes, a 14-bit value): bits 3–0 σ length, bit 4 σ as IMAPB (else IEEE
//! float), bits 6–5 reserved, bits 10–7 ρ length, bit 11 ρ as IMAPB over [−1, 1] (else float),
//! bit 12 sparse.
//!
//! podd writes the long form with σ as IEEE floats (4 bytes: no invoking-set IMAPB range
//! needed) and ρ as 2-byte IMAPB (steps of 2⁻¹⁴ = 6.1e-5), dense. The decoder reads every form;
//! a short-form σ (the invoking set's IMAPB) needs its range ([`decode`]'s `sigma_imapb`).

use super::ber::{read_oid, write_oid};
use super::error::Error;
use super::imapb::Imapb;

/// One SDCC-FLP: the standard deviations of `n` items and their correlation coefficients.
#[derive(Debug, Clone, PartialEq)]
pub struct Sdcc {
    /// σ of each item, in the item's own unit; empty when the pack carries none.
    pub sigma: Vec<f64>,
    /// ρ of the upper triangle, row by row; empty when the pack carries none.
    pub rho: Vec<f64>,
    /// Matrix size `n`.
    pub n: usize,
}

/// ρ's IMAPB length podd writes, bytes.
pub const RHO_BYTES: usize = 4;

impl Sdcc {
    /// The pack of a covariance matrix `cov` (row-major `n × n`, symmetric, units² of the
    /// items). A non-positive variance gives σ 0 and ρ 0 on its row and column.
    pub fn from_covariance(cov: &[Vec<f64>]) -> Self {
        let n = cov.len();
        let sigma: Vec<f64> = (0..n).map(|i| cov[i][i].max(0.0).sqrt()).collect();
        let mut rho = Vec::with_capacity(n * n.saturating_sub(1) / 2);
        for i in 0..n {
            for j in i + 1..n {
                let s = sigma[i] * sigma[j];
                let r = if s > 0.0 { (cov[i][j] / s).clamp(-1.0, 1.0) } else { 0.0 };
                rho.push(if r.is_finite() { r } else { 0.0 });
            }
        }
        Self { sigma, rho, n }
    }

    /// The covariance the pack stands for (`n × n`; σ missing → 0, ρ missing → 0).
    pub fn covariance(&self) -> Vec<Vec<f64>> {
        let s = |i: usize| self.sigma.get(i).copied().unwrap_or(0.0);
        // ρ index of (i, j), i < j, in the row-by-row upper triangle.
        let k = |i: usize, j: usize| i * (2 * self.n - i - 1) / 2 + (j - i - 1);
        (0..self.n)
            .map(|i| {
                (0..self.n)
                    .map(|j| {
                        let r = match i.cmp(&j) {
                            std::cmp::Ordering::Equal => 1.0,
                            std::cmp::Ordering::Less => {
                                self.rho.get(k(i, j)).copied().unwrap_or(0.0)
                            }
                            std::cmp::Ordering::Greater => {
                                self.rho.get(k(j, i)).copied().unwrap_or(0.0)
                            }
                        };
                        r * s(i) * s(j)
                    })
                    .collect()
            })
            .collect()
    }

    /// The value bytes (long parse control, σ 4-byte floats, ρ 2-byte IMAPB, dense).
    pub fn encode(&self, out: &mut Vec<u8>) {
        write_oid(self.n as u64, out);
        let sigma_len: u64 = if self.sigma.is_empty() { 0 } else { 4 };
        let rho_len: u64 = if self.rho.is_empty() { 0 } else { RHO_BYTES as u64 };
        // bit 12 sparse = 0, bit 11 ρ IMAPB, bits 10–7 ρ length, bit 4 σ IMAPB = 0, bits 3–0.
        let control = (1 << 11) | (rho_len << 7) | sigma_len;
        // A BER-OID of two bytes whatever the value (the long form is known by its length).
        out.push(0x80 | ((control >> 7) as u8 & 0x7F));
        out.push((control & 0x7F) as u8);
        for s in &self.sigma {
            out.extend_from_slice(&(*s as f32).to_be_bytes());
        }
        if let Some(m) = rho_mapping(RHO_BYTES) {
            for r in &self.rho {
                m.encode(*r, out);
            }
        }
    }

    /// The value bytes as a `Vec`.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut v = Vec::new();
        self.encode(&mut v);
        v
    }
}

fn rho_mapping(len: usize) -> Option<Imapb> {
    Imapb::new(-1.0, 1.0, len)
}

fn take<'a>(v: &'a [u8], at: &mut usize, n: usize, what: &'static str) -> Result<&'a [u8], Error> {
    let have = v.len().saturating_sub(*at);
    if have < n {
        return Err(Error::Truncated { what, need: n, have });
    }
    let s = &v[*at..*at + n];
    *at += n;
    Ok(s)
}

fn float(b: &[u8]) -> Result<f64, Error> {
    match b.len() {
        4 => Ok(f64::from(f32::from_be_bytes([b[0], b[1], b[2], b[3]]))),
        8 => {
            let mut a = [0u8; 8];
            a.copy_from_slice(b);
            Ok(f64::from_be_bytes(a))
        }
        len => Err(Error::BadLength { tag: 32, len, allowed: "4 or 8 (float)" }),
    }
}

/// Largest matrix size decoded (a pack for more items than any local set has is refused
/// instead of allocating for it).
pub const MAX_MATRIX_SIZE: usize = 256;

/// Decode an SDCC-FLP value. `sigma_imapb`: the invoking set's IMAPB range for σ, used when the
/// pack says σ is IMAPB-mapped (long form bit 4, or the short form's default); without it such
/// a pack is refused.
pub fn decode(v: &[u8], sigma_imapb: Option<(f64, f64)>) -> Result<Sdcc, Error> {
    let mut at = 0;
    let (n, used) = read_oid(v)?;
    at += used;
    let n = usize::try_from(n).unwrap_or(usize::MAX);
    if n == 0 || n > MAX_MATRIX_SIZE {
        return Err(Error::BadValue { tag: 32, reason: "SDCC-FLP matrix size 0 or beyond 256" });
    }
    let (control, used) = read_oid(&v[at..])?;
    at += used;
    let (sigma_len, sigma_imapb_flag, rho_len, rho_imapb, sparse) = match used {
        1 => ((control >> 4) & 0x7, sigma_imapb.is_some(), control & 0x7, true, control & 0x8 != 0),
        2 => (
            control & 0xF,
            control & 0x10 != 0,
            (control >> 7) & 0xF,
            control & (1 << 11) != 0,
            control & (1 << 12) != 0,
        ),
        _ => {
            return Err(Error::BadValue {
                tag: 32,
                reason: "SDCC-FLP parse control beyond 2 bytes",
            });
        }
    };
    let (sigma_len, rho_len) = (sigma_len as usize, rho_len as usize);
    let rho_count = n * (n - 1) / 2;
    let bits = if sparse {
        Some(take(v, &mut at, rho_count.div_ceil(8), "SDCC-FLP bit vector")?)
    } else {
        None
    };
    let mut sigma = Vec::new();
    if sigma_len > 0 {
        let m = if sigma_imapb_flag {
            let (a, b) = sigma_imapb.ok_or(Error::BadValue {
                tag: 32,
                reason: "SDCC-FLP σ is IMAPB, its range unknown",
            })?;
            Some(
                Imapb::new(a, b, sigma_len)
                    .ok_or(Error::BadValue { tag: 32, reason: "SDCC-FLP σ IMAPB length" })?,
            )
        } else {
            None
        };
        for _ in 0..n {
            let b = take(v, &mut at, sigma_len, "SDCC-FLP σ")?;
            sigma.push(match &m {
                Some(m) => m.decode_f64(b)?,
                None => float(b)?,
            });
        }
    }
    let mut rho = Vec::new();
    if rho_len > 0 {
        let m = if rho_imapb {
            Some(
                rho_mapping(rho_len)
                    .ok_or(Error::BadValue { tag: 32, reason: "SDCC-FLP ρ IMAPB length" })?,
            )
        } else {
            None
        };
        for i in 0..rho_count {
            if let Some(bits) = bits
                && bits[i / 8] & (0x80 >> (i % 8)) == 0
            {
                rho.push(0.0);
                continue;
            }
            let b = take(v, &mut at, rho_len, "SDCC-FLP ρ")?;
            rho.push(match &m {
                Some(m) => m.decode_f64(b)?,
                None => float(b)?,
            });
        }
    }
    if at != v.len() {
        return Err(Error::TrailingBytes(v.len() - at));
    }
    Ok(Sdcc { sigma, rho, n })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_layout_by_hand() {
        // n = 2, σ = (0.5, 2.0), ρ = 0.5: size 0x02; long control: ρ IMAPB (bit 11), ρ length 4
        // (bits 10–7), σ length 4 → 0x0A04 → BER-OID 0x94 0x04; σ as f32; ρ 4-byte IMAPB.
        let s = Sdcc { sigma: vec![0.5, 2.0], rho: vec![0.5], n: 2 };
        let b = s.to_bytes();
        assert_eq!(&b[..3], &[0x02, 0x94, 0x04]);
        assert_eq!(&b[3..7], &0.5f32.to_be_bytes());
        assert_eq!(&b[7..11], &2.0f32.to_be_bytes());
        assert_eq!(b.len(), 15);
        let d = decode(&b, None).unwrap();
        assert_eq!(d.sigma, vec![0.5, 2.0]);
        assert!((d.rho[0] - 0.5).abs() < 1e-8, "{:?}", d.rho);
    }

    #[test]
    fn a_covariance_round_trips_to_the_rho_step() {
        let c = vec![vec![4.0, 1.2, -0.3], vec![1.2, 1.0, 0.0], vec![-0.3, 0.0, 0.09]];
        let s = Sdcc::from_covariance(&c);
        let back = decode(&s.to_bytes(), None).unwrap().covariance();
        for i in 0..3 {
            for j in 0..3 {
                let tol =
                    1e-7 * c[i][i].max(c[j][j]) + 2.0 * 2f64.powi(-30) * (c[i][i] * c[j][j]).sqrt();
                assert!(
                    (back[i][j] - c[i][j]).abs() <= tol,
                    "{i}{j}: {} vs {}",
                    back[i][j],
                    c[i][j]
                );
            }
        }
    }

    #[test]
    fn short_form_sparse_and_imapb_sigma_are_read() {
        // n = 3: short control σ length 2, sparse, ρ length 1 → 0b010_1_001 = 0x29; bit vector
        // 0b010_00000: only ρ₁₃ sent. σ IMAPB over [0, 10] (the invoking set's).
        let sm = Imapb::new(0.0, 10.0, 2).unwrap();
        let rm = Imapb::new(-1.0, 1.0, 1).unwrap();
        let mut b = vec![0x03, 0x29, 0b0100_0000];
        for s in [1.0, 2.0, 3.0] {
            sm.encode(s, &mut b);
        }
        rm.encode(-0.5, &mut b);
        let d = decode(&b, Some((0.0, 10.0))).unwrap();
        assert_eq!(d.n, 3);
        assert!(
            d.sigma.iter().zip([1.0, 2.0, 3.0]).all(|(a, e)| (a - e).abs() < 1e-3),
            "{:?}",
            d.sigma
        );
        assert_eq!(d.rho[0], 0.0);
        assert!((d.rho[1] + 0.5).abs() < 0.01 && d.rho[2] == 0.0, "{:?}", d.rho);
        // Without the invoking set's range the short form's σ cannot be read.
        assert!(decode(&b, None).is_err());
    }

    #[test]
    fn truncation_and_garbage_never_panic() {
        let s = Sdcc::from_covariance(&[vec![1.0, 0.5], vec![0.5, 1.0]]).to_bytes();
        for k in 0..s.len() {
            assert!(decode(&s[..k], None).is_err(), "prefix {k}");
        }
        let mut x = 0x1234_5678u32;
        for _ in 0..20_000 {
            let len = (x % 40) as usize;
            let b: Vec<u8> = (0..len)
                .map(|_| {
                    x ^= x << 13;
                    x ^= x >> 17;
                    x ^= x << 5;
                    x as u8
                })
                .collect();
            let _ = decode(&b, Some((0.0, 1.0)));
        }
    }
}
