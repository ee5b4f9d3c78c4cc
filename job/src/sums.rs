//! The byte encoding of a batch's sums on the wire (`BatchSums.sums` in render.proto) and
//! in the journal: for every pixel, row-major, the three sums then the three sums of squares.
//! The sample count is not sent: every pixel of a batch has the batch's sample count.
//!
//! Each value is a u128 fixed-point number, but few of its 16 bytes carry information: a sum of
//! f32 samples has zero bytes above its magnitude and, converted exactly, zero bytes below its
//! smallest sample's precision. So a value is sent as one byte `(low << 4) | high`, the indices
//! of its lowest and highest non-zero little-endian bytes, followed by bytes `low..=high`; zero
//! is the single byte [`ZERO`] (`low > high`). A Cornell box batch takes about half of the
//! 96 bytes a pixel of the plain u128s, and every byte kept is one less to send, hash, write
//! and copy. Pure bytes: no protobuf here.

use crate::film::PixelSum;

/// The most bytes a pixel can take: six values of one header byte and 16 value bytes.
pub const MAX_BYTES_PER_PIXEL: usize = 6 * 17;
/// The header byte of a zero value.
const ZERO: u8 = 0x10;

/// Append one value's bytes.
#[inline]
fn put(v: u128, out: &mut Vec<u8>) {
    if v == 0 {
        out.push(ZERO);
        return;
    }
    let low = (v.trailing_zeros() / 8) as usize;
    let high = ((127 - v.leading_zeros()) / 8) as usize;
    out.push(((low << 4) | high) as u8);
    out.extend_from_slice(&v.to_le_bytes()[low..=high]);
}

/// Read one value at `*at`, moving `*at` past it; `None` if the bytes end early or the header
/// is impossible (then `*at` is just past the header).
#[inline]
fn take(bytes: &[u8], at: &mut usize) -> Option<u128> {
    let rest = bytes.get(*at..)?;
    let header = *rest.first()?;
    let (low, high) = ((header >> 4) as u32, (header & 15) as u32);
    *at += 1;
    if low > high {
        return (header == ZERO).then_some(0);
    }
    let len = (high - low + 1) as usize;
    if rest.len() < 1 + len {
        return None;
    }
    // One unaligned load of the 16 bytes after the header (zero-padded near the end), masked.
    let loaded = match rest.get(1..17) {
        Some(window) => u128::from_le_bytes(window.try_into().expect("16 bytes")),
        None => {
            let mut le = [0u8; 16];
            le[..rest.len() - 1].copy_from_slice(&rest[1..]);
            u128::from_le_bytes(le)
        }
    };
    let kept = if len == 16 {
        loaded
    } else {
        loaded & ((1u128 << (8 * len)) - 1)
    };
    *at += len;
    Some(kept << (8 * low))
}

/// Encode sums (all with the same count) for the wire.
pub fn encode_sums(sums: &[PixelSum]) -> Vec<u8> {
    let mut out = Vec::with_capacity(sums.len() * MAX_BYTES_PER_PIXEL / 2);
    for p in sums {
        let (sum, sum_sq) = (p.sum, p.sum_sq);
        for v in sum.iter().chain(&sum_sq) {
            put(*v, &mut out);
        }
    }
    out
}

/// Why a batch's bytes were refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SumsError {
    #[error("sums end or break at byte {at} of {len}, in pixel {pixel} of {pixels}")]
    Malformed {
        at: usize,
        len: usize,
        pixel: usize,
        pixels: usize,
    },
    #[error("sums hold {extra} bytes more than the {pixels} pixels of the tile")]
    TrailingBytes { extra: usize, pixels: usize },
    #[error("pixel {pixel}: its sums are impossible for {count} samples (Σx² < (Σx)²/n)")]
    Inconsistent { pixel: usize, count: u64 },
}

/// `v` as f64 to within a few ulps, from two hardware conversions (the exact u128 one is a
/// slow software routine). Good enough for a plausibility check, never for an image.
#[inline]
fn approx_f64(v: u128) -> f64 {
    use crate::film::TWO_64;
    (v >> 64) as u64 as f64 * TWO_64 + v as u64 as f64
}

/// Cauchy–Schwarz, `(Σx)² ≤ n Σx²` per channel, with room for the fixed-point rounding: each
/// sample's square is truncated by at most 2⁻⁴⁸; allow that, and 1e-9 relative.
#[inline]
fn consistent(p: &PixelSum) -> bool {
    if p.count == 0 {
        return true;
    }
    let n = p.count as f64;
    (0..3).all(|c| {
        let m = approx_f64(p.sum[c]) * 2f64.powi(-crate::film::SUM_FRAC_BITS) / n;
        let sq = approx_f64(p.sum_sq[c]) * 2f64.powi(-crate::film::SQ_FRAC_BITS);
        sq >= n * m * m * (1.0 - 1e-9) - n * 2f64.powi(-48)
    })
}

/// Decode `pixels` pixels' sums of `count` samples each, checking that the bytes hold exactly
/// that many pixels and that every pixel is consistent (Cauchy–Schwarz: `(Σx)² ≤ n Σx²`, with
/// room for the fixed-point rounding).
pub fn decode_sums(bytes: &[u8], pixels: usize, count: u64) -> Result<Vec<PixelSum>, SumsError> {
    let mut out = Vec::with_capacity(pixels);
    decode_sums_into(bytes, pixels, count, &mut out)?;
    Ok(out)
}

/// [`decode_sums`] into `out` (cleared first), so a caller decoding many batches reuses one
/// buffer. On an error `out` holds an unspecified prefix.
pub fn decode_sums_into(
    bytes: &[u8],
    pixels: usize,
    count: u64,
    out: &mut Vec<PixelSum>,
) -> Result<(), SumsError> {
    out.clear();
    out.reserve(pixels);
    let mut at = 0;
    for i in 0..pixels {
        let mut v = [0u128; 6];
        for slot in &mut v {
            *slot = take(bytes, &mut at).ok_or(SumsError::Malformed {
                at,
                len: bytes.len(),
                pixel: i,
                pixels,
            })?;
        }
        let p = PixelSum {
            sum: [v[0], v[1], v[2]],
            sum_sq: [v[3], v[4], v[5]],
            count,
        };
        if !consistent(&p) {
            return Err(SumsError::Inconsistent { pixel: i, count });
        }
        out.push(p);
    }
    if at != bytes.len() {
        return Err(SumsError::TrailingBytes {
            extra: bytes.len() - at,
            pixels,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3A;

    #[test]
    fn sums_round_trip_and_bad_bytes_are_refused() {
        let mut sums = vec![PixelSum::default(); 5];
        for (i, p) in sums.iter_mut().enumerate() {
            for k in 0..7 {
                p.add_sample(Vec3A::new(i as f32 * 0.3, k as f32, 1e-6 * k as f32));
            }
        }
        let bytes = encode_sums(&sums);
        assert_eq!(decode_sums(&bytes, 5, 7).unwrap(), sums);
        assert!(matches!(
            decode_sums(&bytes[..bytes.len() - 1], 5, 7),
            Err(SumsError::Malformed { pixel: 4, .. })
        ));
        let mut longer = bytes.clone();
        longer.push(ZERO);
        assert!(matches!(
            decode_sums(&longer, 5, 7),
            Err(SumsError::TrailingBytes { extra: 1, .. })
        ));
        // An impossible header (low > high, not the zero byte).
        assert!(matches!(
            decode_sums(&[0x21], 1, 7),
            Err(SumsError::Malformed { pixel: 0, .. })
        ));
        // A forged pixel: a large sum with a zero sum of squares.
        let mut forged = sums.clone();
        forged[1].sum_sq[0] = 0;
        assert!(matches!(
            decode_sums(&encode_sums(&forged), 5, 7),
            Err(SumsError::Inconsistent { pixel: 1, .. })
        ));
    }

    #[test]
    fn every_value_round_trips_in_its_significant_bytes() {
        let values = [
            0u128,
            1,
            255,
            256,
            1 << 64,
            (1 << 64) | 1,
            u128::MAX,
            u128::MAX << 120,
            0xdead_beef << 37,
        ];
        for v in values {
            let mut bytes = Vec::new();
            put(v, &mut bytes);
            let expected = if v == 0 {
                1
            } else {
                1 + (128 - v.leading_zeros() as usize).div_ceil(8) - v.trailing_zeros() as usize / 8
            };
            assert_eq!(bytes.len(), expected, "{v:#x}");
            let mut at = 0;
            assert_eq!(take(&bytes, &mut at), Some(v));
            assert_eq!(at, bytes.len());
        }
        // Non-canonical but well-formed bytes decode to the value they spell.
        let mut at = 0;
        assert_eq!(take(&[0x01, 5, 0], &mut at), Some(5));
    }

    #[test]
    fn values_of_every_width_and_position_round_trip_in_a_stream() {
        // Every (lowest byte, highest byte) pair, so both the unaligned-load path and the
        // byte-by-byte path near the end see every shape.
        let mut sums = Vec::new();
        let mut values = Vec::new();
        for low in 0..16u32 {
            for high in low..16u32 {
                let v = (u128::MAX >> (8 * (15 - high))) & (u128::MAX << (8 * low));
                values.push(v ^ (0x5a5a << (8 * low)) | (1 << (8 * low)) | (1 << (8 * high + 7)));
            }
        }
        values.push(0);
        for chunk in values.chunks(6) {
            let mut v = [0u128; 6];
            v[..chunk.len()].copy_from_slice(chunk);
            sums.push(PixelSum {
                sum: [v[0], v[1], v[2]],
                sum_sq: [v[3], v[4], v[5]],
                count: 0,
            });
        }
        let bytes = encode_sums(&sums);
        assert_eq!(decode_sums(&bytes, sums.len(), 0).unwrap(), sums);
    }

    #[test]
    fn a_rendered_batch_takes_about_half_the_plain_bytes() {
        // Radiance of a few magnitudes, as the Cornell box's pixels have.
        let mut sums = vec![PixelSum::default(); 256];
        for (i, p) in sums.iter_mut().enumerate() {
            for k in 0..16 {
                let x = 0.01 + ((i * 16 + k) as f32 * 0.618).fract();
                p.add_sample(Vec3A::new(x, 0.5 * x, 0.25 * x));
            }
        }
        let per_pixel = encode_sums(&sums).len() as f64 / sums.len() as f64;
        assert!(per_pixel < 60.0, "{per_pixel} bytes a pixel");
    }
}
