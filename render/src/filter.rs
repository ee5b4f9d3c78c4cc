//! The pixel filter by filter importance sampling: a pixel's value is `∫ f(x) L(c + x) dx`
//! over the film, `f` the filter normalised over the part of its support inside the film and
//! `c` the pixel's centre. Each sample draws its offset `x` from `f` along each axis (the
//! filter is separable) and counts, with weight one, for its own pixel, so a tile's sums need
//! no neighbour's samples. A splatting film with the same filter (Mitsuba's, which drops what
//! lands outside the film) converges to the same value.

use tessera_scene::PixelFilter;

/// Samples film positions along one axis.
#[derive(Clone, Debug, PartialEq)]
pub enum FilterSampler {
    /// A uniform position in the pixel: `i + u`, bit for bit.
    Box,
    /// A step profile.
    Steps(Box<StepProfile>),
}

/// A step profile on `2·STEPS` equal bins over `[−radius, radius)`, with its cumulative
/// integral at the bins' edges.
#[derive(Clone, Debug, PartialEq)]
pub struct StepProfile {
    radius: f64,
    /// The profile's value on each bin, left to right.
    values: [f64; 2 * STEPS],
    /// `cdf[k]`: the profile's integral from `−radius` to the left edge of bin `k`.
    cdf: [f64; 2 * STEPS + 1],
}

const STEPS: usize = 31;

impl FilterSampler {
    pub fn new(filter: &PixelFilter) -> FilterSampler {
        match filter {
            PixelFilter::Box => FilterSampler::Box,
            PixelFilter::Steps { radius, values } => {
                let radius = *radius as f64;
                let width = radius / STEPS as f64;
                // Bin k < STEPS lies left of the centre: |x| falls in step STEPS − 1 − k.
                let value = |k: usize| {
                    let step = if k < STEPS { STEPS - 1 - k } else { k - STEPS };
                    (values[step] as f64).max(0.0)
                };
                let values: [f64; 2 * STEPS] = std::array::from_fn(value);
                let mut cdf = [0.0; 2 * STEPS + 1];
                for k in 0..2 * STEPS {
                    cdf[k + 1] = cdf[k] + values[k] * width;
                }
                FilterSampler::Steps(Box::new(StepProfile {
                    radius,
                    values,
                    cdf,
                }))
            }
        }
    }

    /// The film coordinate (in pixels) of a sample of pixel `i` of a film `n` pixels wide,
    /// from `u` in [0, 1): `i + u` for the box; otherwise the pixel's centre plus an offset
    /// drawn from the profile restricted to the film, `[0, n)`.
    #[inline]
    pub fn position(&self, i: u32, n: u32, u: f32) -> f32 {
        let FilterSampler::Steps(profile) = self else {
            return i as f32 + u;
        };
        let StepProfile {
            radius,
            values,
            cdf,
        } = profile.as_ref();
        let centre = i as f64 + 0.5;
        let lo = (-centre).max(-radius);
        let hi = (n as f64 - centre).min(*radius);
        let width = radius / STEPS as f64;
        let integral = |x: f64| -> f64 {
            let t = ((x + radius) / width).clamp(0.0, (2 * STEPS) as f64);
            let k = (t as usize).min(2 * STEPS - 1);
            cdf[k] + values[k] * (t - k as f64) * width
        };
        let (a, b) = (integral(lo), integral(hi));
        if !(b > a) {
            return i as f32 + u;
        }
        let target = a + u as f64 * (b - a);
        // The bin holding the target: the last edge at or below it, among bins of weight > 0.
        let k = cdf
            .partition_point(|&c| c <= target)
            .saturating_sub(1)
            .min(2 * STEPS - 1);
        let within = if values[k] > 0.0 {
            (target - cdf[k]) / (values[k] * width)
        } else {
            0.0
        };
        let x = -radius + (k as f64 + within.clamp(0.0, 1.0)) * width;
        let x = x.clamp(lo, hi);
        // Stay inside the film (the right edge is open).
        let p = (centre + x) as f32;
        p.clamp(0.0, (n as f32).next_down_f32())
    }
}

/// `next_down` for f32 (stable in std only recently).
trait NextDown {
    fn next_down_f32(self) -> f32;
}

impl NextDown for f32 {
    fn next_down_f32(self) -> f32 {
        if self > 0.0 {
            f32::from_bits(self.to_bits() - 1)
        } else {
            self
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_box_is_the_pixel_plus_u_bit_for_bit() {
        let b = FilterSampler::new(&PixelFilter::Box);
        for u in [0.0f32, 0.3, 0.999_999] {
            assert_eq!(b.position(7, 16, u).to_bits(), (7.0f32 + u).to_bits());
        }
    }

    /// Positions from stratified `u` follow the profile: each bin of the histogram holds its
    /// share of the profile's integral (a deterministic test: exact up to stratification).
    #[test]
    fn positions_follow_the_filter_profile_inside_the_film() {
        let filter = PixelFilter::gaussian(0.5);
        let s = FilterSampler::new(&filter);
        let PixelFilter::Steps { radius, values } = filter else {
            unreachable!()
        };
        let n = 1 << 16;
        // A pixel far from the edges: the whole profile.
        let mut bins = [0u32; 62];
        for j in 0..n {
            let p = s.position(10, 64, (j as f32 + 0.5) / n as f32) as f64 - 10.5;
            let k = ((p + radius as f64) / (radius as f64 / 31.0)).floor() as usize;
            bins[k.min(61)] += 1;
        }
        let total: f64 = values.iter().map(|&v| v as f64).sum::<f64>() * 2.0;
        for (k, &count) in bins.iter().enumerate() {
            let step = if k < 31 { 30 - k } else { k - 31 };
            let expected = values[step] as f64 / total * n as f64;
            assert!(
                (count as f64 - expected).abs() <= 2.0,
                "bin {k}: {count} vs {expected}"
            );
        }
        // At the film's edge no sample leaves it, and the mean moves inwards.
        let mut sum = 0.0;
        for j in 0..n {
            let p = s.position(0, 64, (j as f32 + 0.5) / n as f32);
            assert!((0.0..64.0).contains(&p), "{p}");
            sum += p as f64;
        }
        assert!(sum / n as f64 > 0.5);
        let tent = FilterSampler::new(&PixelFilter::tent(1.0));
        for j in 0..1000 {
            let p = tent.position(3, 8, j as f32 / 1000.0);
            assert!((2.5..4.5).contains(&p), "{p}");
        }
    }
}
