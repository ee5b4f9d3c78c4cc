//! The byte encoding of a batch's sums on the wire (`SubmitRequest.sums` in render.proto): for
//! every pixel, row-major, the three sums then the three sums of squares, each a little-endian
//! u128 — 96 bytes a pixel. The sample count is not sent: every pixel of a batch has the
//! batch's sample count. Pure bytes: no protobuf here.

use crate::film::PixelSum;

pub const BYTES_PER_PIXEL: usize = 96;

/// Encode sums (all with the same count) for the wire.
pub fn encode_sums(sums: &[PixelSum]) -> Vec<u8> {
    let mut out = Vec::with_capacity(sums.len() * BYTES_PER_PIXEL);
    for p in sums {
        for v in p.sum.iter().chain(&p.sum_sq) {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    out
}

/// Why a batch's bytes were refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SumsError {
    #[error("sums hold {got} bytes; a tile of {pixels} pixels needs {expected}")]
    WrongSize {
        got: usize,
        pixels: usize,
        expected: usize,
    },
    #[error("pixel {pixel}: its sums are impossible for {count} samples (Σx² < (Σx)²/n)")]
    Inconsistent { pixel: usize, count: u64 },
}

/// Decode `pixels` pixels' sums of `count` samples each, checking the size and that every pixel
/// is consistent (Cauchy–Schwarz: `(Σx)² ≤ n Σx²`, with room for the fixed-point rounding).
pub fn decode_sums(bytes: &[u8], pixels: usize, count: u64) -> Result<Vec<PixelSum>, SumsError> {
    let expected = pixels * BYTES_PER_PIXEL;
    if bytes.len() != expected {
        return Err(SumsError::WrongSize {
            got: bytes.len(),
            pixels,
            expected,
        });
    }
    let mut out = Vec::with_capacity(pixels);
    for (i, chunk) in bytes.chunks_exact(BYTES_PER_PIXEL).enumerate() {
        let word = |k: usize| u128::from_le_bytes(chunk[k * 16..(k + 1) * 16].try_into().unwrap());
        let p = PixelSum {
            sum: [word(0), word(1), word(2)],
            sum_sq: [word(3), word(4), word(5)],
            count,
        };
        let mean = p.mean();
        for (c, m) in mean.iter().enumerate() {
            let sq = p.sum_sq[c] as f64 * 2f64.powi(-crate::film::SQ_FRAC_BITS);
            // Each sample's square is truncated by at most 2^-48: allow that, and 1e-9 relative.
            let floor = count as f64 * m * m * (1.0 - 1e-9) - count as f64 * 2f64.powi(-48);
            if sq < floor {
                return Err(SumsError::Inconsistent { pixel: i, count });
            }
        }
        out.push(p);
    }
    Ok(out)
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
            decode_sums(&bytes[1..], 5, 7),
            Err(SumsError::WrongSize { .. })
        ));
        // A forged pixel: a large sum with a zero sum of squares.
        let mut forged = bytes.clone();
        forged[4 * 16..5 * 16].fill(0);
        assert!(matches!(
            decode_sums(&forged, 5, 7),
            Err(SumsError::Inconsistent { pixel: 0, .. })
        ));
    }
}
