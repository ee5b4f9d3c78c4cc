//! `power`: each emitter with probability proportional to its flux `Φ_s`, from a cumulative
//! table built once per scene. A guide table (Chen and Asau's) narrows the search of a scene
//! of many emitters to the few entries of one bucket: the same emitter as a search of the whole
//! table, found without its cache misses.

use glam::Vec3A;

use super::emitter::Emitter;
use super::sampler::{LightChoice, LightSampler};

#[derive(Clone, Debug)]
pub struct PowerLightSampler {
    /// Cumulative flux of the emitters; `cdf[i]` = Σ_{j ≤ i} Φ_j.
    cdf: Vec<f64>,
    /// `Φ_i / ΣΦ`.
    pmf: Vec<f32>,
    /// `guide[b]`: the first emitter whose cumulative flux exceeds `b / B` of the total, for
    /// `B = guide.len() − 1` equal buckets of the target (empty for few emitters).
    guide: Vec<u32>,
}

/// Below this many emitters the whole table is searched.
const GUIDED_FROM: usize = 1024;

impl PowerLightSampler {
    pub fn new(emitters: &[Emitter]) -> PowerLightSampler {
        let mut total = 0.0f64;
        let cdf: Vec<f64> = emitters
            .iter()
            .map(|e| {
                total += e.power as f64;
                total
            })
            .collect();
        let pmf = emitters
            .iter()
            .map(|e| (e.power as f64 / total) as f32)
            .collect();
        let guide = guide_table(&cdf);
        PowerLightSampler { cdf, pmf, guide }
    }
}

impl LightSampler for PowerLightSampler {
    #[inline(always)]
    fn sample(&self, emitters: &[Emitter], _p: Vec3A, _n: Vec3A, u: f32) -> Option<LightChoice> {
        let count = emitters.len();
        if count == 0 {
            return None;
        }
        let total = *self.cdf.last()?;
        let target = u as f64 * total;
        let i = self.first_above(target, total).min(count - 1);
        Some(LightChoice {
            emitter: i,
            pmf: self.pmf[i],
        })
    }

    fn pmf(&self, _emitters: &[Emitter], _p: Vec3A, _n: Vec3A, s: usize) -> f32 {
        self.pmf[s]
    }
}

impl PowerLightSampler {
    /// The first index whose cumulative flux exceeds `target` (in `[0, total]`): the whole
    /// table's `partition_point`, searched only between the guide's entries around `target`.
    #[inline(always)]
    fn first_above(&self, target: f64, total: f64) -> usize {
        if self.guide.is_empty() {
            return self.cdf.partition_point(|&c| c <= target);
        }
        self.first_above_guided(target, total)
    }

    /// [`first_above`](Self::first_above) through the guide table (kept out of line: a
    /// scene of few emitters, searched whole, carries none of it).
    #[inline(never)]
    fn first_above_guided(&self, target: f64, total: f64) -> usize {
        let buckets = self.guide.len() - 1;
        let b = ((target / total * buckets as f64) as usize).min(buckets - 1);
        // Every entry before `guide[b]` is at most b/B · total ≤ target; every entry from
        // `guide[b + 1]` on exceeds (b + 1)/B · total > target, unless rounding put the target
        // at the bucket's edge: then the search goes on past it.
        let (lo, hi) = (self.guide[b] as usize, self.guide[b + 1] as usize);
        let lo = if lo > 0 && self.cdf[lo - 1] > target {
            0
        } else {
            lo
        };
        let hi = if hi < self.cdf.len() && self.cdf[hi] <= target {
            self.cdf.len()
        } else {
            (hi + 1).min(self.cdf.len())
        };
        lo + self.cdf[lo..hi].partition_point(|&c| c <= target)
    }
}

/// The guide table of a cumulative table: one bucket per emitter, at most 2^16.
fn guide_table(cdf: &[f64]) -> Vec<u32> {
    if cdf.len() < GUIDED_FROM {
        return Vec::new();
    }
    let total = *cdf.last().expect("non-empty");
    let buckets = cdf.len().min(1 << 16);
    (0..=buckets)
        .map(|b| {
            let edge = b as f64 / buckets as f64 * total;
            cdf.partition_point(|&c| c <= edge) as u32
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The guided search finds exactly what a search of the whole table finds, for every
    /// target, bucket edges and uneven fluxes included.
    #[test]
    fn the_guide_table_finds_what_the_whole_search_finds() {
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        let mut total = 0.0;
        let cdf: Vec<f64> = (0..5000)
            .map(|i| {
                // Runs of zero flux and a few huge emitters.
                let phi = match next() % 10 {
                    0 => 0.0,
                    1 => 1e6,
                    _ => (next() % 1000) as f64 / 7.0,
                };
                total += phi + if i == 0 { 1.0 } else { 0.0 };
                total
            })
            .collect();
        let sampler = PowerLightSampler {
            pmf: vec![0.0; cdf.len()],
            guide: guide_table(&cdf),
            cdf: cdf.clone(),
        };
        assert!(!sampler.guide.is_empty());
        let total = *cdf.last().unwrap();
        let mut targets: Vec<f64> = (0..200_000)
            .map(|_| (next() >> 40) as f32 / (1u64 << 24) as f32)
            .map(|u| u as f64 * total)
            .collect();
        targets.extend(cdf.iter().copied());
        targets.extend([0.0, total]);
        for t in targets {
            assert_eq!(
                sampler.first_above(t, total),
                cdf.partition_point(|&c| c <= t),
                "target {t}"
            );
        }
    }
}
