//! `L_direct`: at a surface point, ONE emitter chosen by the light sampler, one point on it,
//! one shadow ray (ESTIMATOR.md, section 3).

use glam::Vec3A;
use tessera_job::PathStats;

use super::visibility::Visibility;
use crate::light::{LightSampler, LightSamplers};
use crate::material::{Bsdf, Frame};
use crate::scene::Scene;

/// Where a path meets a surface, ready for shading.
#[derive(Clone, Copy, Debug)]
pub struct SurfacePoint {
    /// The triangle it lies on.
    pub prim: u32,
    /// Its barycentric weights on that triangle.
    pub b: [f32; 3],
    pub p: Vec3A,
    /// A bound on the rounding error of each coordinate of `p`.
    pub p_error: Vec3A,
    /// The unit geometric normal, turned to the side of `wo`.
    pub n: Vec3A,
    /// The shading frame (its normal on the side of `wo`).
    pub frame: Frame,
}

impl SurfacePoint {
    #[inline]
    pub fn at(scene: &Scene, prim: u32, b: [f32; 3], wo: Vec3A) -> SurfacePoint {
        let (p, p_error) = scene.triangle(prim).point_with_error(b, 7);
        let ng = scene.normals[prim as usize];
        let n = if ng.dot(wo) >= 0.0 { ng } else { -ng };
        SurfacePoint {
            prim,
            b,
            p,
            p_error,
            n,
            frame: Frame::from_normal(n),
        }
    }
}

/// `L_direct(p, o)` with ONE emitter sample: `Le f_r V |cosθ| cosθ_r / (|pr|² pdf(r))`, with
/// `pdf(r) = pmf(s) / A_s` per unit area. `wo` is local to `sp.frame`. Zero when the point on
/// the emitter faces away, the BSDF sends nothing toward it, or `visibility` finds the segment
/// to it blocked.
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn estimate_direct(
    visibility: &impl Visibility,
    scene: &Scene,
    lights: &LightSamplers,
    sp: &SurfacePoint,
    bsdf: &Bsdf,
    wo: Vec3A,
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
    let f = bsdf.f(wo, sp.frame.to_local(wi));
    if f.is_black() || cos_theta_r <= 0.0 {
        return Vec3A::ZERO;
    }
    let cos_theta = sp.n.dot(wi).abs();
    let geometry_term = cos_theta * cos_theta_r / dist2;

    if visibility.occluded(scene, sp, &r, emitter, wi, stats) {
        return Vec3A::ZERO;
    }
    emitter.le * f.colour * (f.scale * geometry_term / r.pdf_area)
}
