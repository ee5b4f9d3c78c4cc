//! Direct lighting's two choices (docs/estimator.md §3): which ONE emitter, by a discrete
//! `pmf(s)` over the emitters ([`LightSampler`]), and a point on it ([`Emitter::sample`], per
//! unit area). Any pmf is unbiased as long as it is positive for every emitter that can light
//! the point; the strategies differ only in variance. Each strategy is its own type in its own
//! module; [`LightSamplers`] is the one place that picks among them for a
//! [`LightSamplerKind`].

mod emitter;
mod power;
mod sampler;
mod spatial;
pub mod tree;
mod uniform;

use glam::Vec3A;
use tessera_job::LightSamplerKind;

pub use emitter::{Emitter, EmitterSample};
pub use power::PowerLightSampler;
pub use sampler::{LightChoice, LightSampler};
pub use spatial::{SpatialLightSampler, spatial_weight};
pub use tree::LightTree;
pub use uniform::UniformLightSampler;

/// Above this many emitters, `spatial` descends a light hierarchy instead of weighing every
/// emitter at every shading point.
pub const SPATIAL_EXACT_MAX: usize = 64;

/// The light sampler a job's settings ask for, built once per scene and job.
#[derive(Clone, Debug)]
pub enum LightSamplers {
    Uniform(UniformLightSampler),
    Power(PowerLightSampler),
    /// `spatial` with at most [`SPATIAL_EXACT_MAX`] emitters: every emitter weighed.
    Spatial(SpatialLightSampler),
    /// `spatial` with more: the light hierarchy.
    Tree(LightTree),
}

impl LightSamplers {
    pub fn new(kind: LightSamplerKind, emitters: &[Emitter]) -> LightSamplers {
        match kind {
            LightSamplerKind::Uniform => LightSamplers::Uniform(UniformLightSampler),
            LightSamplerKind::Power => LightSamplers::Power(PowerLightSampler::new(emitters)),
            LightSamplerKind::Spatial if emitters.len() > SPATIAL_EXACT_MAX => {
                LightSamplers::Tree(LightTree::build(emitters))
            }
            LightSamplerKind::Spatial => LightSamplers::Spatial(SpatialLightSampler),
        }
    }
}

impl LightSampler for LightSamplers {
    #[inline]
    fn sample(&self, emitters: &[Emitter], p: Vec3A, n: Vec3A, u: f32) -> Option<LightChoice> {
        match self {
            LightSamplers::Uniform(s) => s.sample(emitters, p, n, u),
            LightSamplers::Power(s) => s.sample(emitters, p, n, u),
            LightSamplers::Spatial(s) => s.sample(emitters, p, n, u),
            LightSamplers::Tree(s) => LightSampler::sample(s, emitters, p, n, u),
        }
    }

    fn pmf(&self, emitters: &[Emitter], p: Vec3A, n: Vec3A, s: usize) -> f32 {
        match self {
            LightSamplers::Uniform(l) => l.pmf(emitters, p, n, s),
            LightSamplers::Power(l) => l.pmf(emitters, p, n, s),
            LightSamplers::Spatial(l) => l.pmf(emitters, p, n, s),
            LightSamplers::Tree(l) => LightSampler::pmf(l, emitters, p, n, s),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Triangle;
    use glam::vec3a;

    fn emitter(shape: Triangle, le: f32) -> Emitter {
        Emitter::new(0, shape, shape.normal().unwrap(), Vec3A::splat(le))
    }

    fn lights() -> Vec<Emitter> {
        // Facing down (−y) at various heights and powers.
        (0..7)
            .map(|i| {
                let x = i as f32 * 2.0 - 6.0;
                let y = 1.0 + i as f32;
                let t = Triangle::new(vec3a(x, y, 0.0), vec3a(x + 1.0, y, 0.0), vec3a(x, y, 1.0));
                emitter(t, 10f32.powi(i - 3))
            })
            .collect()
    }

    #[test]
    fn each_pmf_sums_to_one_and_agrees_with_its_sampler() {
        let emitters = lights();
        let p = vec3a(0.3, 0.0, 0.2);
        let n = vec3a(0.0, 1.0, 0.0);
        for &kind in LightSamplerKind::ALL {
            let sampler = LightSamplers::new(kind, &emitters);
            let sum: f32 = (0..emitters.len())
                .map(|s| sampler.pmf(&emitters, p, n, s))
                .sum();
            assert!((sum - 1.0).abs() < 1e-5, "{kind:?} sums to {sum}");
            // The frequency of each choice over a fine grid of u matches its pmf.
            let m = 100_000;
            let mut counts = vec![0usize; emitters.len()];
            for j in 0..m {
                let c = sampler
                    .sample(&emitters, p, n, (j as f32 + 0.5) / m as f32)
                    .unwrap();
                assert_eq!(c.pmf, sampler.pmf(&emitters, p, n, c.emitter));
                counts[c.emitter] += 1;
            }
            for (s, count) in counts.iter().enumerate() {
                let expect = sampler.pmf(&emitters, p, n, s);
                assert!(
                    (*count as f32 / m as f32 - expect).abs() < 2e-4,
                    "{kind:?} emitter {s}"
                );
            }
        }
    }

    #[test]
    fn spatial_is_zero_only_where_an_emitter_cannot_contribute() {
        let e = &lights()[0];
        // Above the downward-facing emitter: behind its plane.
        assert_eq!(spatial_weight(e, vec3a(-6.0, 10.0, 0.0), Vec3A::Y), 0.0);
        // Below it but facing away: the whole triangle is under the tangent plane.
        assert_eq!(spatial_weight(e, vec3a(-6.0, 0.0, 0.0), -Vec3A::Y), 0.0);
        // Grazing: the centroid is below the tangent plane but a vertex is above it.
        let p = vec3a(-5.5, 0.99, 0.3);
        assert!((e.centroid - p).dot(Vec3A::X) < 0.0);
        assert!(spatial_weight(e, p, Vec3A::X) > 0.0);
        assert!(spatial_weight(e, vec3a(-5.5, 0.0, 0.3), Vec3A::Y) > 0.0);
    }
}
