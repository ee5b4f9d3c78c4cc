//! `uniform`: every emitter with probability `1 / |S|`.

use glam::Vec3A;

use super::emitter::Emitter;
use super::sampler::{LightChoice, LightSampler};

#[derive(Clone, Debug, Default)]
pub struct UniformLightSampler;

impl LightSampler for UniformLightSampler {
    #[inline]
    fn sample(&self, emitters: &[Emitter], _p: Vec3A, _n: Vec3A, u: f32) -> Option<LightChoice> {
        let count = emitters.len();
        if count == 0 {
            return None;
        }
        let i = ((u * count as f32) as usize).min(count - 1);
        Some(LightChoice {
            emitter: i,
            pmf: 1.0 / count as f32,
        })
    }

    fn pmf(&self, emitters: &[Emitter], _p: Vec3A, _n: Vec3A, _s: usize) -> f32 {
        1.0 / emitters.len() as f32
    }
}
