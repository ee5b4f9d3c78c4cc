//! `L_direct`: at a surface point, ONE emitter chosen by the light sampler, one point on it,
//! one shadow ray (docs/estimator.md §3), weighted by multiple importance sampling against
//! the BSDF's own sampling of the same light (§8) when MIS is on.

use glam::Vec3A;
use tessera_job::PathStats;

use super::surface::SurfacePoint;
use super::visibility::Visibility;
use crate::light::{LightSampler, LightSamplers};
use crate::material::{Bsdf, BsdfValue};
use crate::scene::Scene;

/// Veach's power heuristic for two strategies of densities `a` (the one whose sample is
/// weighted) and `b`, in the same measure: `a² / (a² + b²)`.
#[inline]
pub fn power_heuristic(a: f32, b: f32) -> f32 {
    let (a2, b2) = (a * a, b * b);
    if a2.is_infinite() {
        return 1.0;
    }
    if !(a2 + b2 > 0.0) {
        return 0.0;
    }
    a2 / (a2 + b2)
}

/// `L_direct(p, o)` with ONE emitter sample: `w_l Le f_r V |cosθ| cosθ_r / (|pr|² pdf(r))`,
/// with `pdf(r) = pmf(s) / A_s` per unit area and, with `mis`, the power-heuristic weight
/// `w_l` of the emitter strategy against the BSDF's (both densities per steradian:
/// `p_light = pdf(r) |pr|² / cosθ_r`); without, `w_l = 1`. `wo` is local to `sp.frame`. Zero
/// when the point on the emitter faces away, the BSDF sends nothing toward it, or `visibility`
/// finds the segment to it blocked.
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn estimate_direct(
    visibility: &impl Visibility,
    scene: &Scene,
    lights: &LightSamplers,
    sp: &SurfacePoint,
    bsdf: &Bsdf,
    wo: Vec3A,
    mis: bool,
    u_light: f32,
    u_point: (f32, f32),
    stats: &mut PathStats,
) -> Vec3A {
    let Some(choice) = lights.sample(&scene.emitters, sp.p, sp.n, u_light) else {
        return Vec3A::ZERO;
    };
    let emitter = &scene.emitters[choice.emitter];
    let r = emitter.sample(choice.pmf, u_point);
    let to_light = r.p - sp.p;
    let dist2 = to_light.length_squared();
    if !(dist2 > 0.0) {
        return Vec3A::ZERO;
    }
    let wi = to_light / dist2.sqrt();
    let cos_theta_r = emitter.normal.dot(-wi);
    let wi_local = sp.frame.to_local(wi);
    let f = if sp.sides_agree(wi, wi_local) {
        bsdf.f(wo, wi_local)
    } else {
        BsdfValue::ZERO
    };
    if f.is_black() || cos_theta_r <= 0.0 {
        return Vec3A::ZERO;
    }
    let cos_theta = wi_local.z.abs();
    let geometry_term = cos_theta * cos_theta_r / dist2;
    if visibility.occluded(scene, sp, &r, emitter, wi, stats) {
        return Vec3A::ZERO;
    }
    let weight = if mis {
        let pdf_light = r.pdf_area * dist2 / cos_theta_r;
        power_heuristic(pdf_light, bsdf.pdf(wo, wi_local))
    } else {
        1.0
    };
    emitter.le * f.colour * (f.scale * geometry_term / r.pdf_area * weight)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_power_heuristic_weights_sum_to_one() {
        for (a, b) in [(1.0f32, 1.0f32), (3.0, 0.5), (1e-20, 4.0), (0.0, 2.0)] {
            let s = power_heuristic(a, b) + power_heuristic(b, a);
            assert!((s - 1.0).abs() < 1e-6, "{a} {b}: {s}");
        }
        assert_eq!(power_heuristic(0.0, 0.0), 0.0);
        assert_eq!(power_heuristic(f32::INFINITY, 1.0), 1.0);
    }
}
