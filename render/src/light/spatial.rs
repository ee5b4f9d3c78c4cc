//! `spatial` for few emitters: at every shading point, each emitter with probability
//! proportional to its bounded contribution `Φ cosθ cosθ_r / d²` there, weighing every emitter
//! (O(|S|) a point; the light hierarchy of `tree.rs` is used above 64 emitters).

use glam::Vec3A;

use super::emitter::Emitter;
use super::sampler::{LightChoice, LightSampler};

#[derive(Clone, Debug, Default)]
pub struct SpatialLightSampler;

impl LightSampler for SpatialLightSampler {
    #[inline]
    fn sample(&self, emitters: &[Emitter], p: Vec3A, n: Vec3A, u: f32) -> Option<LightChoice> {
        if emitters.is_empty() {
            return None;
        }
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

    fn pmf(&self, emitters: &[Emitter], p: Vec3A, n: Vec3A, s: usize) -> f32 {
        let total: f32 = emitters.iter().map(|e| spatial_weight(e, p, n)).sum();
        if total > 0.0 {
            spatial_weight(&emitters[s], p, n) / total
        } else {
            0.0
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
