//! Choosing the ONE emitter that direct lighting samples at a shading point: a discrete
//! `pmf(s)` over the emitters (ESTIMATOR.md, section 3). Any pmf is unbiased as long as it is
//! positive for every emitter that can light the point; the three differ only in variance.

use glam::Vec3A;

use crate::light_tree::LightTree;
use crate::scene::Emitter;

/// Above this many emitters, `spatial` descends a light hierarchy instead of weighing every
/// emitter at every shading point.
pub const SPATIAL_EXACT_MAX: usize = 64;

/// How direct lighting picks its one emitter.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum LightSamplerKind {
    /// `pmf(s) = 1 / |S|`.
    Uniform,
    /// `pmf(s) ∝ Φ_s`, the emitter's flux (built once per scene).
    #[default]
    Power,
    /// `pmf(s) ∝ Φ_s cosθ cosθ_r / |pr|²` at the shading point, with the cosines bounded over the
    /// emitter's extent (so no emitter that may light the point gets 0). Costs O(|S|) per point.
    Spatial,
}

/// The emitter chosen and the probability of choosing it (a discrete pmf, no measure).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightChoice {
    pub emitter: usize,
    pub pmf: f32,
}

pub struct LightSampler {
    kind: LightSamplerKind,
    /// Cumulative flux of the emitters (for `power`); `cdf[i]` = Σ_{j ≤ i} Φ_j.
    cdf: Vec<f64>,
    /// `Φ_i / ΣΦ` (the `power` pmf).
    power_pmf: Vec<f32>,
    /// The hierarchy `spatial` uses for many emitters.
    tree: Option<LightTree>,
}

impl LightSampler {
    pub fn new(kind: LightSamplerKind, emitters: &[Emitter]) -> Self {
        let mut total = 0.0f64;
        let cdf = emitters
            .iter()
            .map(|e| {
                total += e.power as f64;
                total
            })
            .collect();
        let power_pmf = emitters
            .iter()
            .map(|e| (e.power as f64 / total) as f32)
            .collect();
        let tree = (kind == LightSamplerKind::Spatial && emitters.len() > SPATIAL_EXACT_MAX)
            .then(|| LightTree::build(emitters));
        LightSampler {
            kind,
            cdf,
            power_pmf,
            tree,
        }
    }

    pub fn kind(&self) -> LightSamplerKind {
        self.kind
    }

    /// Choose an emitter with `u` in [0, 1) for a point `p` whose unit normal `n` faces the
    /// side being shaded. `None` when no emitter can light `p`.
    #[inline]
    pub fn sample(&self, emitters: &[Emitter], p: Vec3A, n: Vec3A, u: f32) -> Option<LightChoice> {
        let count = emitters.len();
        if count == 0 {
            return None;
        }
        match self.kind {
            LightSamplerKind::Uniform => {
                let i = ((u * count as f32) as usize).min(count - 1);
                Some(LightChoice {
                    emitter: i,
                    pmf: 1.0 / count as f32,
                })
            }
            LightSamplerKind::Power => {
                let total = *self.cdf.last()?;
                let target = u as f64 * total;
                let i = self.cdf.partition_point(|&c| c <= target).min(count - 1);
                Some(LightChoice {
                    emitter: i,
                    pmf: self.power_pmf[i],
                })
            }
            LightSamplerKind::Spatial if self.tree.is_some() => {
                let (emitter, pmf) = self.tree.as_ref()?.sample(p, n, u)?;
                Some(LightChoice { emitter, pmf })
            }
            LightSamplerKind::Spatial => {
                let total: f32 = emitters.iter().map(|e| spatial_weight(e, p, n)).sum();
                if !(total > 0.0) {
                    return None;
                }
                let target = u * total;
                let mut acc = 0.0f32;
                let mut last_positive = None;
                for (i, e) in emitters.iter().enumerate() {
                    let w = spatial_weight(e, p, n);
                    if w > 0.0 {
                        acc += w;
                        last_positive = Some((i, w));
                        if acc > target {
                            return Some(LightChoice {
                                emitter: i,
                                pmf: w / total,
                            });
                        }
                    }
                }
                last_positive.map(|(i, w)| LightChoice {
                    emitter: i,
                    pmf: w / total,
                })
            }
        }
    }

    /// The probability that [`sample`](Self::sample) picks emitter `s` at `p` (for tests).
    pub fn pmf(&self, emitters: &[Emitter], p: Vec3A, n: Vec3A, s: usize) -> f32 {
        match self.kind {
            LightSamplerKind::Uniform => 1.0 / emitters.len() as f32,
            LightSamplerKind::Power => self.power_pmf[s],
            LightSamplerKind::Spatial if self.tree.is_some() => {
                self.tree.as_ref().map_or(0.0, |t| t.pmf(p, n, s))
            }
            LightSamplerKind::Spatial => {
                let total: f32 = emitters.iter().map(|e| spatial_weight(e, p, n)).sum();
                if total > 0.0 {
                    spatial_weight(&emitters[s], p, n) / total
                } else {
                    0.0
                }
            }
        }
    }
}

/// `cos(max(θ − α, 0))`: the largest cosine of any direction within `α` of one at angle `θ`
/// (`cos_theta`, and `cos_alpha`/`sin_alpha` of the bounding cone's half-angle).
#[inline]
fn bounded_cos(cos_theta: f32, cos_alpha: f32, sin_alpha: f32) -> f32 {
    if cos_theta >= cos_alpha {
        return 1.0;
    }
    let sin_theta = (1.0 - cos_theta * cos_theta).max(0.0).sqrt();
    cos_theta * cos_alpha + sin_theta * sin_alpha
}

/// The `spatial` importance of emitter `e` at `p` (normal `n`): `Φ cosθ cosθ_r / d²` with both
/// cosines bounded over the cone that holds the emitter's bounding sphere, floored so that an
/// emitter which can light `p` never gets 0. Exactly 0 only when it cannot: `p` is behind the
/// emitter's plane, or the whole triangle is below `p`'s tangent plane.
#[inline]
pub fn spatial_weight(e: &Emitter, p: Vec3A, n: Vec3A) -> f32 {
    const FLOOR: f32 = 1e-3;
    if (p - e.centroid).dot(e.normal) <= 0.0 {
        return 0.0;
    }
    if e.shape.p.iter().all(|v| (*v - p).dot(n) <= 0.0) {
        return 0.0;
    }
    let d = e.centroid - p;
    let d2 = d.length_squared();
    let r2 = e.radius * e.radius;
    if d2 <= r2 {
        // Inside the bounding sphere: the angles cannot be bounded.
        return e.power / r2.max(f32::MIN_POSITIVE);
    }
    let dist = d2.sqrt();
    let wi = d / dist;
    let sin_alpha = e.radius / dist;
    let cos_alpha = (1.0 - sin_alpha * sin_alpha).max(0.0).sqrt();
    let cos_theta = bounded_cos(n.dot(wi), cos_alpha, sin_alpha).max(FLOOR);
    let cos_theta_r = bounded_cos(e.normal.dot(-wi), cos_alpha, sin_alpha).max(FLOOR);
    e.power * cos_theta * cos_theta_r / d2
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
        for kind in [
            LightSamplerKind::Uniform,
            LightSamplerKind::Power,
            LightSamplerKind::Spatial,
        ] {
            let sampler = LightSampler::new(kind, &emitters);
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
