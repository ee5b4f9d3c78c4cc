//! The visibility term `V(p, r)` of direct lighting: whether the segment between a shading
//! point and a point sampled on an emitter is blocked. [`BvhVisibility`] is the renderer's test;
//! [`super::visibility_reference`] holds the alternatives it is measured against, behind the
//! `testing` feature.

use glam::Vec3A;
use tessera_job::PathStats;

use super::surface::SurfacePoint;
use crate::geometry::offset_ray_origin;
use crate::light::{Emitter, EmitterSample};
use crate::scene::Scene;

/// A shadow ray stops this fraction of its length short of the emitter (pbrt-v4's value).
pub const SHADOW_EPSILON: f32 = 1e-4;

/// `V(p, r) = 0`: whether something lies between `sp` and the point `r` on `emitter`, in the
/// unit direction `wi` from `sp.p` toward `r.p`.
pub trait Visibility: Sync {
    fn occluded(
        &self,
        scene: &Scene,
        sp: &SurfacePoint,
        r: &EmitterSample,
        emitter: &Emitter,
        wi: Vec3A,
        stats: &mut PathStats,
    ) -> bool;

    /// `V(p, ∞) = 0`: whether something lies along the unit direction `wi` from `sp`, towards
    /// an emitter at infinity. The origin is moved off the surface by its error bound.
    #[inline]
    fn occluded_to_infinity(
        &self,
        scene: &Scene,
        sp: &SurfacePoint,
        wi: Vec3A,
        stats: &mut PathStats,
    ) -> bool {
        let from = offset_ray_origin(sp.p, sp.p_error, sp.n, wi);
        stats.rays += 1;
        scene.occluded(from, wi, f32::INFINITY)
    }

    /// `V(p, x_l) = 0` for a point light at `distance` along the unit direction `wi` from `sp`:
    /// the ray stops [`SHADOW_EPSILON`] of its length short of the light.
    #[inline]
    fn occluded_to_point(
        &self,
        scene: &Scene,
        sp: &SurfacePoint,
        wi: Vec3A,
        distance: f32,
        stats: &mut PathStats,
    ) -> bool {
        let from = offset_ray_origin(sp.p, sp.p_error, sp.n, wi);
        let len = (sp.p + wi * distance - from).length();
        stats.rays += 1;
        !(len > 0.0) || scene.occluded(from, wi, len * (1.0 - SHADOW_EPSILON))
    }
}

/// The renderer's test: both endpoints moved off their surfaces by their rounding-error bounds
/// (pbrt-v4's offsets), then one any-hit query through the BVH that stops [`SHADOW_EPSILON`] of
/// its length short of the emitter.
#[derive(Clone, Copy, Debug, Default)]
pub struct BvhVisibility;

impl Visibility for BvhVisibility {
    #[inline]
    fn occluded(
        &self,
        scene: &Scene,
        sp: &SurfacePoint,
        r: &EmitterSample,
        emitter: &Emitter,
        wi: Vec3A,
        stats: &mut PathStats,
    ) -> bool {
        let from = offset_ray_origin(sp.p, sp.p_error, sp.n, wi);
        let to = offset_ray_origin(r.p, r.p_error, emitter.normal, -wi);
        let d = to - from;
        let len = d.length();
        stats.rays += 1;
        !(len > 0.0) || scene.occluded(from, d / len, len * (1.0 - SHADOW_EPSILON))
    }
}
