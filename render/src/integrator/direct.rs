//! `L_direct`: at a surface point, ONE emitter chosen by the light sampler, one point on it,
//! one shadow ray (docs/estimator.md §3), weighted by multiple importance sampling against
//! the BSDF's own sampling of the same light (§8) when MIS is on.

use glam::Vec3A;
use tessera_job::PathStats;

use super::surface::SurfacePoint;
use super::visibility::Visibility;
use crate::light::{Light, LightSamplers};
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
/// `p_light = pdf(r) |pr|² / cosθ_r`); without, `w_l = 1`. An emitter at infinity is sampled
/// by a direction instead ([`estimate_direct_infinite`]). `wo` is local to `sp.frame`. Zero
/// when the point on the emitter faces away, the BSDF sends nothing toward it, or `visibility`
/// finds the segment to it blocked.
#[allow(clippy::too_many_arguments)]
#[cfg_attr(not(feature = "profile-split"), inline)]
#[cfg_attr(feature = "profile-split", inline(never))]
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
    let Some(choice) = lights.choose(&scene.emitters, sp.p, sp.n, u_light) else {
        return Vec3A::ZERO;
    };
    let s = match choice.light {
        Light::Triangle(s) => s,
        Light::Infinite(i) => {
            return estimate_direct_infinite(
                visibility, scene, lights, sp, bsdf, wo, mis, i, choice.pmf, u_point, stats,
            );
        }
    };
    let emitter = &scene.emitters[s];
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

/// `L_direct(p, o)` from emitter at infinity `i`, chosen with probability `pmf`: one direction
/// `ω` sampled towards it, `w_l L(ω) f_r V |cosθ| / (pmf · pdf(ω))` with `pdf(ω)` per
/// steradian and, with `mis`, the power-heuristic weight against the BSDF's density of `ω`.
/// A delta light (a sun of angle 0, a point or spot light) gives its irradiance from its one
/// direction, `E f_r V |cosθ| / pmf`, weight 1: no BSDF sample can find it.
#[allow(clippy::too_many_arguments)]
#[inline]
fn estimate_direct_infinite(
    visibility: &impl Visibility,
    scene: &Scene,
    lights: &LightSamplers,
    sp: &SurfacePoint,
    bsdf: &Bsdf,
    wo: Vec3A,
    mis: bool,
    i: usize,
    pmf: f32,
    u_point: (f32, f32),
    stats: &mut PathStats,
) -> Vec3A {
    let Some(ls) = scene.sky.lights[i].sample(sp.p, u_point, lights.environment_sampling) else {
        return Vec3A::ZERO;
    };
    if !(ls.pdf > 0.0) || ls.radiance.max_element() <= 0.0 {
        return Vec3A::ZERO;
    }
    let wi_local = sp.frame.to_local(ls.wi);
    if !sp.sides_agree(ls.wi, wi_local) {
        return Vec3A::ZERO;
    }
    let f = bsdf.f(wo, wi_local);
    if f.is_black() {
        return Vec3A::ZERO;
    }
    let occluded = if ls.distance.is_finite() {
        visibility.occluded_to_point(scene, sp, ls.wi, ls.distance, stats)
    } else {
        visibility.occluded_to_infinity(scene, sp, ls.wi, stats)
    };
    if occluded {
        return Vec3A::ZERO;
    }
    let pdf_light = pmf * ls.pdf;
    let weight = if mis && !ls.delta {
        power_heuristic(pdf_light, bsdf.pdf(wo, wi_local))
    } else {
        1.0
    };
    ls.radiance * f.colour * (f.scale * wi_local.z.abs() / pdf_light * weight)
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
