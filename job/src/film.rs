//! Per-pixel sample sums, the tiles they are rendered in, and the film they merge into.
//!
//! Sums are kept in fixed point (unsigned 128-bit integers), converted exactly from each sample's
//! f32 radiance. Integer addition is associative, so the sums of sample ranges `[a, b)` and
//! `[b, c)` add to exactly the bits of `[a, c)`, in any order: that is what lets the farm split a
//! pixel's samples anywhere and still produce a bit-identical image. A pixel's value is
//! `sum / count`, divided only when the image is written.

use glam::Vec3A;

/// Fractional bits of the radiance sums: radiance down to 2⁻⁶⁴ ≈ 5e-20 is exact, and a pixel's
/// sum may reach 2⁶⁴ ≈ 1.8e19.
pub const SUM_FRAC_BITS: i32 = 64;
/// Fractional bits of the sums of squares (radiance² down to 2⁻⁴⁸ ≈ 3.6e-15, sums up to 2⁸⁰ ≈ 1.2e24).
pub const SQ_FRAC_BITS: i32 = 48;

/// 2⁶⁴ as f64.
pub(crate) const TWO_64: f64 = 18_446_744_073_709_551_616.0;

#[inline]
fn to_fixed(x: f64, frac_bits: i32) -> u128 {
    // `as` truncates, saturates and maps NaN to 0; inputs are finite and ≥ 0. Below 2⁶⁴ the
    // hardware's u64 conversion gives the same bits as the (software) u128 one, much faster.
    let v = x * 2f64.powi(frac_bits);
    if v < TWO_64 {
        v as u64 as u128
    } else {
        v as u128
    }
}

#[inline]
fn from_fixed(v: u128, frac_bits: i32) -> f64 {
    // Below 2⁶⁴ the u64 conversion rounds to the same f64 as the u128 one.
    let f = if v >> 64 == 0 {
        v as u64 as f64
    } else {
        v as f64
    };
    f * 2f64.powi(-frac_bits)
}

/// The sums of one pixel's samples: Σ L, Σ L² (per channel) and the number of samples.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PixelSum {
    pub sum: [u128; 3],
    pub sum_sq: [u128; 3],
    pub count: u64,
}

impl PixelSum {
    /// Add one sample's radiance (finite, ≥ 0 in every channel).
    #[inline]
    pub fn add_sample(&mut self, l: Vec3A) {
        for c in 0..3 {
            let x = l[c] as f64;
            self.sum[c] = self.sum[c].saturating_add(to_fixed(x, SUM_FRAC_BITS));
            self.sum_sq[c] = self.sum_sq[c].saturating_add(to_fixed(x * x, SQ_FRAC_BITS));
        }
        self.count += 1;
    }

    /// Add another set of sums of the same pixel (an exact, order-independent operation).
    #[inline]
    pub fn merge(&mut self, o: &PixelSum) {
        for c in 0..3 {
            self.sum[c] = self.sum[c].saturating_add(o.sum[c]);
            self.sum_sq[c] = self.sum_sq[c].saturating_add(o.sum_sq[c]);
        }
        self.count += o.count;
    }

    /// `sum / count` per channel (0 with no samples).
    pub fn mean(&self) -> [f64; 3] {
        if self.count == 0 {
            return [0.0; 3];
        }
        let n = self.count as f64;
        self.sum.map(|s| from_fixed(s, SUM_FRAC_BITS) / n)
    }

    /// The variance of the mean, `s² / n` with the unbiased sample variance `s²`, per channel
    /// (0 with fewer than two samples).
    pub fn variance_of_mean(&self) -> [f64; 3] {
        if self.count < 2 {
            return [0.0; 3];
        }
        let n = self.count as f64;
        let mean = self.mean();
        let mut v = [0.0; 3];
        for c in 0..3 {
            let sq = from_fixed(self.sum_sq[c], SQ_FRAC_BITS);
            let s2 = ((sq - n * mean[c] * mean[c]) / (n - 1.0)).max(0.0);
            v[c] = s2 / n;
        }
        v
    }
}

/// A rectangle of pixels: columns `[x, x + width)`, rows `[y, y + height)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Tile {
    pub x: u32,
    pub y: u32,
    pub width: u32,
    pub height: u32,
}

impl Tile {
    pub fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }
}

/// Split a `width × height` film into tiles of at most `size × size`, row-major. Every pixel
/// belongs to exactly one tile.
pub fn plan_tiles(width: u32, height: u32, size: u32) -> Vec<Tile> {
    let size = size.max(1);
    let mut tiles = Vec::new();
    for y in (0..height).step_by(size as usize) {
        for x in (0..width).step_by(size as usize) {
            tiles.push(Tile {
                x,
                y,
                width: size.min(width - x),
                height: size.min(height - y),
            });
        }
    }
    tiles
}

/// The whole image's sums.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Film {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<PixelSum>,
}

impl Film {
    pub fn new(width: u32, height: u32) -> Film {
        Film {
            width,
            height,
            pixels: vec![PixelSum::default(); width as usize * height as usize],
        }
    }

    /// Merge a tile's sums (row-major within the tile).
    pub fn add_tile(&mut self, tile: &Tile, sums: &[PixelSum]) {
        debug_assert_eq!(sums.len(), tile.pixel_count());
        for ty in 0..tile.height {
            let row = ((tile.y + ty) * self.width + tile.x) as usize;
            let src = &sums[(ty * tile.width) as usize..][..tile.width as usize];
            for (dst, s) in self.pixels[row..row + tile.width as usize]
                .iter_mut()
                .zip(src)
            {
                dst.merge(s);
            }
        }
    }

    /// Per-pixel means as f32 RGB, row-major.
    pub fn means(&self) -> Vec<[f32; 3]> {
        self.pixels
            .iter()
            .map(|p| p.mean().map(|v| v as f32))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiles_cover_every_pixel_exactly_once() {
        for (w, h, s) in [(256, 256, 32), (37, 5, 8), (1, 1, 16), (100, 61, 7)] {
            let mut covered = vec![0u8; (w * h) as usize];
            for t in plan_tiles(w, h, s) {
                for y in t.y..t.y + t.height {
                    for x in t.x..t.x + t.width {
                        covered[(y * w + x) as usize] += 1;
                    }
                }
            }
            assert!(covered.iter().all(|&c| c == 1), "{w}x{h} tile {s}");
        }
    }

    #[test]
    fn sums_are_exact_and_order_independent() {
        let samples: Vec<Vec3A> = (0..1000)
            .map(|i| {
                let x = ((i * 7919) % 1000) as f32;
                Vec3A::new(x * 1e-7, x * 3.3, 1e6 / (1.0 + x))
            })
            .collect();
        let mut all = PixelSum::default();
        samples.iter().for_each(|s| all.add_sample(*s));
        for split in [0, 1, 333, 999, 1000] {
            let (mut a, mut b) = (PixelSum::default(), PixelSum::default());
            samples[..split].iter().for_each(|s| a.add_sample(*s));
            samples[split..].iter().rev().for_each(|s| b.add_sample(*s));
            b.merge(&a);
            assert_eq!(b, all, "split at {split}");
        }
        let exact: f64 = samples.iter().map(|s| s.y as f64).sum::<f64>() / 1000.0;
        assert!((all.mean()[1] - exact).abs() < 1e-9 * exact);
    }

    #[test]
    fn fast_conversions_equal_the_plain_ones() {
        for x in [
            0.0f64,
            1e-30,
            3.7e-12,
            0.5,
            1.0 - 1e-16,
            1.0,
            255.9,
            65_535.0,
            1e6,
            3.3e12,
            1e20,
            1e30,
        ] {
            for bits in [SUM_FRAC_BITS, SQ_FRAC_BITS] {
                let plain = (x * 2f64.powi(bits)) as u128;
                assert_eq!(to_fixed(x, bits), plain, "to_fixed({x}, {bits})");
                assert_eq!(
                    from_fixed(plain, bits),
                    plain as f64 * 2f64.powi(-bits),
                    "from_fixed of {plain}"
                );
            }
        }
    }

    #[test]
    fn variance_of_the_mean_matches_its_definition() {
        let mut p = PixelSum::default();
        for x in [1.0f32, 2.0, 3.0, 4.0] {
            p.add_sample(Vec3A::splat(x));
        }
        // s² = 5/3, variance of the mean = s² / 4.
        assert!((p.variance_of_mean()[0] - 5.0 / 12.0).abs() < 1e-9);
    }
}
