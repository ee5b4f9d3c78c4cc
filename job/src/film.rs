//! Per-pixel sample sums, the tiles they are rendered in, and the film they merge into.
//!
//! Sums are kept in fixed point (unsigned 128-bit integers), converted exactly from each sample's
//! f32 radiance. Integer addition is associative, so the sums of sample ranges `[a, b)` and
//! `[b, c)` add to exactly the bits of `[a, c)`, in any order: that is what lets the farm split a
//! pixel's samples anywhere and still produce a bit-identical image. A pixel's value is
//! `sum / count`, divided only when the image is written.

use std::sync::Arc;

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
///
/// Packed to 8-byte alignment: 104 bytes, where u128's own 16-byte alignment would pad it to
/// 112. A film at the pixel limit (8192 × 4096) holds 3.5 GB of these; the padding would be
/// 270 MB more. Fields are read and written by value (never borrowed), as packing requires.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[repr(C, packed(8))]
pub struct PixelSum {
    pub sum: [u128; 3],
    pub sum_sq: [u128; 3],
    pub count: u64,
}

/// Bytes of one pixel's sums in memory.
pub const PIXEL_SUM_BYTES: usize = std::mem::size_of::<PixelSum>();
const _: () = assert!(PIXEL_SUM_BYTES == 104);

impl PixelSum {
    /// Add one sample's radiance (finite, ≥ 0 in every channel).
    #[inline]
    pub fn add_sample(&mut self, l: Vec3A) {
        let (mut sum, mut sum_sq) = (self.sum, self.sum_sq);
        for c in 0..3 {
            let x = l[c] as f64;
            sum[c] = sum[c].saturating_add(to_fixed(x, SUM_FRAC_BITS));
            sum_sq[c] = sum_sq[c].saturating_add(to_fixed(x * x, SQ_FRAC_BITS));
        }
        (self.sum, self.sum_sq) = (sum, sum_sq);
        self.count += 1;
    }

    /// Add another set of sums of the same pixel (an exact, order-independent operation).
    #[inline]
    pub fn merge(&mut self, o: &PixelSum) {
        let (mut sum, mut sum_sq) = (self.sum, self.sum_sq);
        let (o_sum, o_sum_sq) = (o.sum, o.sum_sq);
        for c in 0..3 {
            sum[c] = sum[c].saturating_add(o_sum[c]);
            sum_sq[c] = sum_sq[c].saturating_add(o_sum_sq[c]);
        }
        (self.sum, self.sum_sq) = (sum, sum_sq);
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
        let sum_sq = self.sum_sq;
        let mut v = [0.0; 3];
        for c in 0..3 {
            let sq = from_fixed(sum_sq[c], SQ_FRAC_BITS);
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

/// The whole image's sums, kept per tile of a fixed size (the job's tiles, row-major): a tile
/// no sample has reached yet costs nothing, and each tile's sums are shared copy-on-write, so
/// [`Film::clone`] is a snapshot that copies only pointers; a merge afterwards copies the one
/// tile it changes, and only while a snapshot still holds it.
#[derive(Clone, Debug)]
pub struct Film {
    pub width: u32,
    pub height: u32,
    tile: u32,
    columns: u32,
    blocks: Vec<Option<Arc<[PixelSum]>>>,
}

impl Film {
    /// An empty film of `width × height` pixels kept in tiles of `tile × tile` (the job's tile
    /// size, so that each merged batch lands in one block).
    pub fn new(width: u32, height: u32, tile: u32) -> Film {
        let tile = tile.max(1);
        let columns = width.div_ceil(tile);
        let rows = height.div_ceil(tile);
        Film {
            width,
            height,
            tile,
            columns,
            blocks: vec![None; columns as usize * rows as usize],
        }
    }

    /// The film's tiles, row-major: block `i` of the film is tile `i` of this list.
    pub fn tiles(&self) -> Vec<Tile> {
        plan_tiles(self.width, self.height, self.tile)
    }

    fn block_tile(&self, index: usize) -> Tile {
        let (bx, by) = (index as u32 % self.columns, index as u32 / self.columns);
        let (x, y) = (bx * self.tile, by * self.tile);
        Tile {
            x,
            y,
            width: self.tile.min(self.width - x),
            height: self.tile.min(self.height - y),
        }
    }

    /// The block holding tile `index`, allocated (zero) on first use, copied first if a
    /// snapshot still shares it.
    fn block_mut(&mut self, index: usize) -> &mut [PixelSum] {
        let pixels = self.block_tile(index).pixel_count();
        let block =
            self.blocks[index].get_or_insert_with(|| vec![PixelSum::default(); pixels].into());
        Arc::make_mut(block)
    }

    /// Merge a tile's sums (row-major within the tile). A tile of the film's own grid merges
    /// into its block directly; any other rectangle pixel by pixel.
    pub fn add_tile(&mut self, tile: &Tile, sums: &[PixelSum]) {
        debug_assert_eq!(sums.len(), tile.pixel_count());
        if tile.x.is_multiple_of(self.tile) && tile.y.is_multiple_of(self.tile) {
            let index = (tile.y / self.tile * self.columns + tile.x / self.tile) as usize;
            if index < self.blocks.len() && self.block_tile(index) == *tile {
                for (dst, s) in self.block_mut(index).iter_mut().zip(sums) {
                    dst.merge(s);
                }
                return;
            }
        }
        for ty in 0..tile.height {
            for tx in 0..tile.width {
                let (x, y) = (tile.x + tx, tile.y + ty);
                let (index, at) = self.locate(x, y);
                self.block_mut(index)[at].merge(&sums[(ty * tile.width + tx) as usize]);
            }
        }
    }

    /// Replace tile `index`'s sums (counts included) by `sums`, as read back from a snapshot.
    pub fn set_tile(&mut self, index: usize, sums: Vec<PixelSum>) {
        debug_assert_eq!(sums.len(), self.block_tile(index).pixel_count());
        self.blocks[index] = Some(sums.into());
    }

    /// The block and the position in it of pixel `(x, y)`.
    fn locate(&self, x: u32, y: u32) -> (usize, usize) {
        let (bx, by) = (x / self.tile, y / self.tile);
        let index = (by * self.columns + bx) as usize;
        let width = self.tile.min(self.width - bx * self.tile);
        (
            index,
            ((y - by * self.tile) * width + (x - bx * self.tile)) as usize,
        )
    }

    /// Pixel `(x, y)`'s sums (zero where no sample has landed).
    pub fn pixel(&self, x: u32, y: u32) -> PixelSum {
        let (index, at) = self.locate(x, y);
        self.blocks[index]
            .as_ref()
            .map_or_else(PixelSum::default, |b| b[at])
    }

    /// Pixel `i`'s sums, counting row-major (`i = y · width + x`).
    pub fn pixel_at(&self, i: usize) -> PixelSum {
        self.pixel(
            (i % self.width as usize) as u32,
            (i / self.width as usize) as u32,
        )
    }

    /// The number of pixels.
    pub fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// Every pixel's sums, row-major, in one vector (for tools and tests; the film itself never
    /// holds them so).
    pub fn row_major(&self) -> Vec<PixelSum> {
        self.pixels().collect()
    }

    /// Every pixel's sums, row-major.
    pub fn pixels(&self) -> impl Iterator<Item = PixelSum> + '_ {
        (0..self.height).flat_map(move |y| (0..self.width).map(move |x| self.pixel(x, y)))
    }

    /// The tiles that hold sums: index, rectangle, sums (row-major within the tile).
    pub fn tiles_with_sums(&self) -> impl Iterator<Item = (usize, Tile, &[PixelSum])> + '_ {
        self.blocks
            .iter()
            .enumerate()
            .filter_map(|(i, b)| b.as_deref().map(|b| (i, self.block_tile(i), b)))
    }

    /// The number of samples over all pixels.
    pub fn samples(&self) -> u64 {
        self.tiles_with_sums()
            .flat_map(|(_, _, b)| b.iter().map(|p| p.count))
            .sum()
    }

    /// Bytes of sums held (the tiles that samples have reached).
    pub fn bytes_held(&self) -> usize {
        self.tiles_with_sums()
            .map(|(_, _, b)| b.len() * PIXEL_SUM_BYTES)
            .sum()
    }

    /// Per-pixel means as f32 RGB, row-major.
    pub fn means(&self) -> Vec<[f32; 3]> {
        self.pixels().map(|p| p.mean().map(|v| v as f32)).collect()
    }
}

impl PartialEq for Film {
    /// Same size and the same sums in every pixel (a tile never reached equals one of zeros).
    fn eq(&self, other: &Film) -> bool {
        self.width == other.width && self.height == other.height && self.pixels().eq(other.pixels())
    }
}

impl Eq for Film {}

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

    fn sample_sum(seed: u32) -> PixelSum {
        let mut p = PixelSum::default();
        p.add_sample(Vec3A::new(seed as f32, 0.5, 1.0 / (1.0 + seed as f32)));
        p
    }

    #[test]
    fn a_tiled_film_merges_any_rectangle_like_a_plain_grid() {
        let (w, h) = (37u32, 21u32);
        let mut film = Film::new(w, h, 8);
        let mut plain = vec![PixelSum::default(); (w * h) as usize];
        // The film's own tiles, then rectangles across tile borders.
        let mut rects = plan_tiles(w, h, 8);
        rects.extend(plan_tiles(w, h, 5));
        rects.push(Tile {
            x: 3,
            y: 19,
            width: 34,
            height: 2,
        });
        for (k, r) in rects.iter().enumerate() {
            let sums: Vec<PixelSum> = (0..r.pixel_count())
                .map(|i| sample_sum(k as u32 * 1000 + i as u32))
                .collect();
            film.add_tile(r, &sums);
            for ty in 0..r.height {
                for tx in 0..r.width {
                    plain[((r.y + ty) * w + r.x + tx) as usize]
                        .merge(&sums[(ty * r.width + tx) as usize]);
                }
            }
        }
        assert!(film.pixels().eq(plain.iter().copied()));
        assert_eq!(film.samples(), plain.iter().map(|p| p.count).sum::<u64>());
    }

    #[test]
    fn tiles_without_samples_cost_nothing_and_a_clone_is_a_snapshot() {
        let mut film = Film::new(8192, 4096, 32);
        assert_eq!(film.bytes_held(), 0);
        let tile = film.tiles()[5];
        let sums = vec![sample_sum(1); tile.pixel_count()];
        film.add_tile(&tile, &sums);
        assert_eq!(film.bytes_held(), 32 * 32 * PIXEL_SUM_BYTES);
        let snapshot = film.clone();
        film.add_tile(&tile, &sums);
        assert_eq!(snapshot.pixel(tile.x, tile.y).count, 1);
        assert_eq!(film.pixel(tile.x, tile.y).count, 2);
        assert_eq!(film.pixel(0, 0), PixelSum::default());
        assert_ne!(film, snapshot);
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
