//! Where a path meets a surface: the point with its error bound, the geometric normal, the
//! shading frame, the texture coordinates.
//!
//! Shading normals (`vn`) follow pbrt-v3's rule: the BSDF is evaluated in the frame of the
//! interpolated normal, but the geometric normal decides whether light is reflected or
//! transmitted — a direction on the far side of the geometric surface is not reflected, one on
//! the near side not transmitted, whatever the shading frame says ([`SurfacePoint::sides_agree`])
//! — so no light leaks through a surface because its normals are smooth.

use glam::Vec3A;

use crate::material::Frame;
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
    /// Whether `wo` is on the front side (that of the counter-clockwise normal).
    pub front: bool,
    /// The shading frame, its normal turned to the side of `wo` (`wo.z ≥ 0` in it).
    pub frame: Frame,
    /// The shading normal is interpolated (it may differ from `n`).
    pub smooth: bool,
    /// Texture coordinates, if the face has them.
    pub uv: Option<[f32; 2]>,
}

impl SurfacePoint {
    #[cfg_attr(not(feature = "profile-split"), inline)]
    #[cfg_attr(feature = "profile-split", inline(never))]
    pub fn at(scene: &Scene, prim: u32, b: [f32; 3], wo: Vec3A) -> SurfacePoint {
        let (p, p_error) = scene.triangle(prim).point_with_error(b, 7);
        let ng = scene.normals[prim as usize];
        let front = ng.dot(wo) >= 0.0;
        let n = if front { ng } else { -ng };
        let shading = scene.mesh.triangle_normals(prim as usize).and_then(|v| {
            let s = v[0] * b[0] + v[1] * b[1] + v[2] * b[2];
            let len = s.length();
            (len > 0.0 && len.is_finite()).then(|| {
                let s = s / len;
                if s.dot(wo) >= 0.0 { s } else { -s }
            })
        });
        SurfacePoint {
            prim,
            b,
            p,
            p_error,
            n,
            front,
            frame: Frame::from_normal(shading.unwrap_or(n)),
            smooth: shading.is_some(),
            uv: scene.uv(prim, b),
        }
    }

    /// Whether a (world) direction `wi`, local `wi_local`, is reflected or transmitted alike
    /// by the geometric and the shading normal (always so without shading normals).
    #[inline]
    pub fn sides_agree(&self, wi: Vec3A, wi_local: Vec3A) -> bool {
        !self.smooth || ((wi.dot(self.n) > 0.0) == (wi_local.z > 0.0))
    }
}
