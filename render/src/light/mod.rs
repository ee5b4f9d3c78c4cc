//! Direct lighting's two choices (docs/estimator.md §3): which ONE emitter, by a discrete
//! `pmf(s)` over the emitters ([`LightSampler`]), and a point on it ([`Emitter::sample`], per
//! unit area) or, for an emitter at infinity ([`sky`]), a direction towards it (per
//! steradian). Any pmf is unbiased as long as it is positive for every emitter that can light
//! the point; the strategies differ only in variance. Each strategy over the triangles is its
//! own type in its own module; [`LightSamplers`] is the one place that picks among them for a
//! [`LightSamplerKind`] and shares the choice with the emitters at infinity.

mod distribution;
mod emitter;
pub mod environment;
pub mod point;
mod power;
mod sampler;
pub mod sky;
mod spatial;
pub mod sun;
pub mod tree;
mod uniform;

use glam::Vec3A;
use tessera_job::{EnvironmentSampling, LightSamplerKind};

pub use emitter::{Emitter, EmitterSample};
pub use power::PowerLightSampler;
pub use sampler::{LightChoice, LightSampler};
pub use sky::{InfiniteLight, Sky, SkySample};
pub use spatial::{SpatialLightSampler, spatial_weight};
pub use tree::LightTree;
pub use uniform::UniformLightSampler;

/// Above this many emitters, `spatial` descends a light hierarchy instead of weighing every
/// emitter at every shading point.
pub const SPATIAL_EXACT_MAX: usize = 64;

/// The strategy over the triangle emitters a job's settings ask for.
#[derive(Clone, Debug)]
enum TriangleSampler {
    Uniform(UniformLightSampler),
    Power(PowerLightSampler),
    /// `spatial` with at most [`SPATIAL_EXACT_MAX`] emitters: every emitter weighed.
    Spatial(SpatialLightSampler),
    /// `spatial` with more: the light hierarchy.
    Tree(LightTree),
}

impl TriangleSampler {
    fn new(kind: LightSamplerKind, emitters: &[Emitter]) -> TriangleSampler {
        match kind {
            LightSamplerKind::Uniform => TriangleSampler::Uniform(UniformLightSampler),
            LightSamplerKind::Power => TriangleSampler::Power(PowerLightSampler::new(emitters)),
            LightSamplerKind::Spatial if emitters.len() > SPATIAL_EXACT_MAX => {
                TriangleSampler::Tree(LightTree::build(emitters))
            }
            LightSamplerKind::Spatial => TriangleSampler::Spatial(SpatialLightSampler),
        }
    }
}

// Always inlined into the path loop (the tree's descent stays out of line): a call here cost
// the Cornell box a few percent.
impl LightSampler for TriangleSampler {
    #[inline(always)]
    fn sample(&self, emitters: &[Emitter], p: Vec3A, n: Vec3A, u: f32) -> Option<LightChoice> {
        match self {
            TriangleSampler::Uniform(s) => s.sample(emitters, p, n, u),
            TriangleSampler::Power(s) => s.sample(emitters, p, n, u),
            TriangleSampler::Spatial(s) => s.sample(emitters, p, n, u),
            TriangleSampler::Tree(s) => LightSampler::sample(s, emitters, p, n, u),
        }
    }

    #[inline(always)]
    fn pmf(&self, emitters: &[Emitter], p: Vec3A, n: Vec3A, s: usize) -> f32 {
        match self {
            TriangleSampler::Uniform(l) => l.pmf(emitters, p, n, s),
            TriangleSampler::Power(l) => l.pmf(emitters, p, n, s),
            TriangleSampler::Spatial(l) => l.pmf(emitters, p, n, s),
            TriangleSampler::Tree(l) => LightSampler::pmf(l, emitters, p, n, s),
        }
    }
}

/// Which emitter direct lighting chose.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Light {
    /// `Scene::emitters[i]`.
    Triangle(usize),
    /// `Sky::lights[i]`.
    Infinite(usize),
}

/// The emitter chosen and the probability of choosing it (a discrete pmf, no measure).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Chosen {
    pub light: Light,
    pub pmf: f32,
}

/// The one emitter choice of direct lighting, over the triangles and the emitters at infinity,
/// built once per scene and job. The emitters at infinity get, in all (docs/estimator.md §11):
/// `uniform`, `M / (N + M)` of N triangles and M of them, shared equally; `power`, their
/// share of the total power ([`InfiniteLight::power`]), each by its own; `spatial`,
/// `M / (M + 1)` shared equally (pbrt-v4's rule: they cannot be bounded by position, so they
/// weigh as much as all the triangles together). The triangles share the rest by the
/// strategy. Without emitters at infinity the choice is the triangle strategy's, bit for bit.
#[derive(Clone, Debug)]
pub struct LightSamplers {
    triangles: TriangleSampler,
    /// Probability of choosing an emitter at infinity at all.
    p_infinite: f32,
    /// Cumulative probabilities among the emitters at infinity, given one is chosen.
    infinite_cdf: Vec<f32>,
    /// Each emitter at infinity's overall pmf.
    infinite_pmf: Vec<f32>,
    /// How an environment map's directions are sampled.
    pub environment_sampling: EnvironmentSampling,
}

/// The largest f32 below 1.
const ONE_MINUS_EPSILON: f32 = 1.0 - f32::EPSILON / 2.0;

impl LightSamplers {
    pub fn new(
        kind: LightSamplerKind,
        environment_sampling: EnvironmentSampling,
        emitters: &[Emitter],
        sky: &Sky,
    ) -> LightSamplers {
        let (n, m) = (emitters.len(), sky.lights.len());
        let equal = vec![1.0f64; m];
        let (p_infinite, weights) = if m == 0 {
            (0.0, equal)
        } else if n == 0 {
            let powers: Vec<f64> = sky
                .lights
                .iter()
                .map(|l| l.power(sky.radius) as f64)
                .collect();
            let positive = kind == LightSamplerKind::Power && powers.iter().sum::<f64>() > 0.0;
            (1.0, if positive { powers } else { equal })
        } else {
            match kind {
                LightSamplerKind::Uniform => ((m as f64 / (n + m) as f64) as f32, equal),
                LightSamplerKind::Spatial => ((m as f64 / (m + 1) as f64) as f32, equal),
                LightSamplerKind::Power => {
                    let powers: Vec<f64> = sky
                        .lights
                        .iter()
                        .map(|l| l.power(sky.radius) as f64)
                        .collect();
                    let sky_power: f64 = powers.iter().sum();
                    let triangle_power: f64 = emitters.iter().map(|e| e.power as f64).sum();
                    let p = sky_power / (sky_power + triangle_power);
                    if sky_power > 0.0 {
                        (p as f32, powers)
                    } else {
                        (0.0, equal)
                    }
                }
            }
        };
        let total: f64 = weights.iter().sum();
        let mut running = 0.0f64;
        let infinite_cdf = weights
            .iter()
            .map(|w| {
                running += w;
                (running / total) as f32
            })
            .collect();
        let infinite_pmf = weights
            .iter()
            .map(|w| (w / total * p_infinite as f64) as f32)
            .collect();
        LightSamplers {
            triangles: TriangleSampler::new(kind, emitters),
            p_infinite,
            infinite_cdf,
            infinite_pmf,
            environment_sampling,
        }
    }

    /// Choose the one emitter for a point `p` (unit normal `n` facing the side being shaded)
    /// with `u` in [0, 1); `None` when none can light `p`.
    #[inline]
    pub fn choose(&self, emitters: &[Emitter], p: Vec3A, n: Vec3A, u: f32) -> Option<Chosen> {
        if self.p_infinite == 0.0 {
            return self.triangles.sample(emitters, p, n, u).map(|c| Chosen {
                light: Light::Triangle(c.emitter),
                pmf: c.pmf,
            });
        }
        if u < self.p_infinite {
            let u = u / self.p_infinite;
            let m = self.infinite_cdf.len();
            let i = self.infinite_cdf.partition_point(|&c| c <= u).min(m - 1);
            return Some(Chosen {
                light: Light::Infinite(i),
                pmf: self.infinite_pmf[i],
            });
        }
        let u = ((u - self.p_infinite) / (1.0 - self.p_infinite)).min(ONE_MINUS_EPSILON);
        let c = self.triangles.sample(emitters, p, n, u)?;
        Some(Chosen {
            light: Light::Triangle(c.emitter),
            pmf: c.pmf * (1.0 - self.p_infinite),
        })
    }

    /// `pmf(s | p)` of triangle emitter `s`: the probability that [`choose`](Self::choose)
    /// picks it at `p`.
    #[inline]
    pub fn pmf_triangle(&self, emitters: &[Emitter], p: Vec3A, n: Vec3A, s: usize) -> f32 {
        let pmf = self.triangles.pmf(emitters, p, n, s);
        if self.p_infinite == 0.0 {
            pmf
        } else {
            pmf * (1.0 - self.p_infinite)
        }
    }

    /// The probability that [`choose`](Self::choose) picks emitter at infinity `i` (the same
    /// at every point).
    #[inline]
    pub fn pmf_infinite(&self, i: usize) -> f32 {
        self.infinite_pmf[i]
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
            let sampler = LightSamplers::new(kind, Default::default(), &emitters, &Sky::default());
            let sum: f32 = (0..emitters.len())
                .map(|s| sampler.pmf_triangle(&emitters, p, n, s))
                .sum();
            assert!((sum - 1.0).abs() < 1e-5, "{kind:?} sums to {sum}");
            // The frequency of each choice over a fine grid of u matches its pmf.
            let m = 100_000;
            let mut counts = vec![0usize; emitters.len()];
            for j in 0..m {
                let c = sampler
                    .choose(&emitters, p, n, (j as f32 + 0.5) / m as f32)
                    .unwrap();
                let Light::Triangle(s) = c.light else {
                    panic!("no sky here")
                };
                assert_eq!(c.pmf, sampler.pmf_triangle(&emitters, p, n, s));
                counts[s] += 1;
            }
            for (s, count) in counts.iter().enumerate() {
                let expect = sampler.pmf_triangle(&emitters, p, n, s);
                assert!(
                    (*count as f32 / m as f32 - expect).abs() < 2e-4,
                    "{kind:?} emitter {s}"
                );
            }
        }
    }

    /// With emitters at infinity, every strategy's pmfs over triangles and sky add to 1, its
    /// choices come at those frequencies, and the sky's share is the documented one.
    #[test]
    fn the_sky_shares_the_one_choice() {
        use super::environment::{Environment, Radiance};
        use super::sun::Sun;
        let emitters = lights();
        let sky = Sky {
            lights: vec![
                InfiniteLight::Environment(Environment::new(
                    Radiance::Constant(Vec3A::splat(0.5)),
                    1.0,
                    0.0,
                    true,
                )),
                InfiniteLight::Sun(Sun::new(Vec3A::Y, Vec3A::splat(3.0), 0.53)),
            ],
            radius: 4.0,
        };
        let (p, n) = (vec3a(0.3, 0.0, 0.2), Vec3A::Y);
        for &kind in LightSamplerKind::ALL {
            let sampler = LightSamplers::new(kind, Default::default(), &emitters, &sky);
            let triangles: f32 = (0..emitters.len())
                .map(|s| sampler.pmf_triangle(&emitters, p, n, s))
                .sum();
            let infinite = sampler.pmf_infinite(0) + sampler.pmf_infinite(1);
            assert!((triangles + infinite - 1.0).abs() < 1e-5, "{kind:?}");
            let expect = match kind {
                LightSamplerKind::Uniform => 2.0 / 9.0,
                LightSamplerKind::Spatial => 2.0 / 3.0,
                LightSamplerKind::Power => {
                    let sky_power = sky.lights[0].power(4.0) + sky.lights[1].power(4.0);
                    let total: f32 = emitters.iter().map(|e| e.power).sum::<f32>() + sky_power;
                    sky_power / total
                }
            };
            assert!(
                (infinite - expect).abs() < 1e-5,
                "{kind:?}: {infinite} vs {expect}"
            );
            let m = 100_000;
            let mut counts = vec![0usize; emitters.len() + 2];
            for j in 0..m {
                let c = sampler
                    .choose(&emitters, p, n, (j as f32 + 0.5) / m as f32)
                    .unwrap();
                let (k, pmf) = match c.light {
                    Light::Triangle(s) => (s, sampler.pmf_triangle(&emitters, p, n, s)),
                    Light::Infinite(i) => (emitters.len() + i, sampler.pmf_infinite(i)),
                };
                assert!((c.pmf - pmf).abs() <= 1e-6 * pmf, "{kind:?}");
                counts[k] += 1;
            }
            for (k, count) in counts.iter().enumerate() {
                let expect = if k < emitters.len() {
                    sampler.pmf_triangle(&emitters, p, n, k)
                } else {
                    sampler.pmf_infinite(k - emitters.len())
                };
                assert!(
                    (*count as f32 / m as f32 - expect).abs() < 2e-4,
                    "{kind:?} light {k}"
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
