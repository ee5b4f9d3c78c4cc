//! `power`: each emitter with probability proportional to its flux `Φ_s`, from a cumulative
//! table built once per scene.

use glam::Vec3A;

use super::emitter::Emitter;
use super::sampler::{LightChoice, LightSampler};

#[derive(Clone, Debug)]
pub struct PowerLightSampler {
    /// Cumulative flux of the emitters; `cdf[i]` = Σ_{j ≤ i} Φ_j.
    cdf: Vec<f64>,
    /// `Φ_i / ΣΦ`.
    pmf: Vec<f32>,
}

impl PowerLightSampler {
    pub fn new(emitters: &[Emitter]) -> PowerLightSampler {
        let mut total = 0.0f64;
        let cdf = emitters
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
        PowerLightSampler { cdf, pmf }
    }
}

impl LightSampler for PowerLightSampler {
    #[inline]
    fn sample(&self, emitters: &[Emitter], _p: Vec3A, _n: Vec3A, u: f32) -> Option<LightChoice> {
        let count = emitters.len();
        if count == 0 {
            return None;
        }
        let total = *self.cdf.last()?;
        let target = u as f64 * total;
        let i = self.cdf.partition_point(|&c| c <= target).min(count - 1);
        Some(LightChoice {
            emitter: i,
            pmf: self.pmf[i],
        })
    }

    fn pmf(&self, _emitters: &[Emitter], _p: Vec3A, _n: Vec3A, s: usize) -> f32 {
        self.pmf[s]
    }
}
