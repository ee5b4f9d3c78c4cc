//! The visibility term `V(p, r)` of direct lighting: whether the segment between a shading
//! point and a point sampled on an emitter is blocked. [`BvhVisibility`] is the renderer's test;
//! [`ExactVisibility`] is a brute-force double-precision reference that tests every triangle
//! (O(triangles) a ray: for tests and investigations only, behind the `testing` feature).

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

// The alternatives and the reference are test oracles: compiled for tests and investigations
// only (the `testing` feature), so the shipped estimator carries none of them.
#[cfg(any(test, feature = "testing"))]
mod reference;
#[cfg(any(test, feature = "testing"))]
pub use reference::{ExactVisibility, NormalOffsetVisibility, segment_crosses, segment_crossing};

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    #[test]
    fn the_box_tree_finds_exactly_what_the_brute_force_finds() {
        // A crumpled sheet of 2,048 triangles and segments between points on it.
        let n = 32;
        let h = |i: usize, j: usize| ((i * 7 + j * 13) % 11) as f32 * 0.03;
        let mut obj = String::from("mtllib m.mtl\nusemtl m\n");
        for j in 0..=n {
            for i in 0..=n {
                obj += &format!(
                    "v {} {} {}\n",
                    i as f32 / n as f32,
                    h(i, j),
                    j as f32 / n as f32
                );
            }
        }
        for j in 0..n {
            for i in 0..n {
                let a = j * (n + 1) + i + 1;
                obj += &format!(
                    "f {} {} {}\nf {} {} {}\n",
                    a,
                    a + 1,
                    a + n + 2,
                    a,
                    a + n + 2,
                    a + n + 1
                );
            }
        }
        let mut files = std::collections::BTreeMap::new();
        files.insert("m.obj".to_string(), obj.into_bytes());
        files.insert("m.mtl".to_string(), b"newmtl m\nKd 0.5 0.5 0.5\n".to_vec());
        files.insert(
            "scene.toml".to_string(),
            b"[camera]\neye = [0.5, 2.0, -1.0]\ntarget = [0.5, 0.0, 0.5]\nup = [0.0, 1.0, 0.0]\nvfov = 40.0\n[film]\nwidth = 4\nheight = 4\n[[mesh]]\nobj = \"m.obj\"\n".to_vec(),
        );
        let bundle = tessera_job::Bundle {
            name: "sheet".into(),
            scene_file: "scene.toml".into(),
            files,
        };
        let scene = Scene::load(&bundle).unwrap();
        let exact = ExactVisibility::new(&scene);
        let count = scene.triangle_count() as u32;
        let (mut blocked, mut checked) = (0, 0);
        for k in 0..4000u32 {
            let (from, to) = ((k * 7919) % count, (k * 104_729 + 13) % count);
            let u = ((k as f32 * 0.618).fract(), (k as f32 * 0.414).fract());
            let bf = scene.triangle(from).uniform_barycentrics(u);
            let bt = scene.triangle(to).uniform_barycentrics((u.1, u.0));
            let fast = exact.blocker(from, bf, to, bt);
            let slow = exact.blocker_brute_force(from, bf, to, bt);
            assert_eq!(fast.is_some(), slow.is_some(), "segment {k}");
            blocked += slow.is_some() as u32;
            checked += 1;
        }
        assert!(
            blocked > 100 && checked - blocked > 100,
            "both outcomes: {blocked} of {checked}"
        );
    }

    #[test]
    fn a_segment_crosses_only_what_lies_between_its_ends() {
        let tri = [DVec3::ZERO, DVec3::X, DVec3::Y];
        let (above, below) = (DVec3::new(0.2, 0.2, 1.0), DVec3::new(0.2, 0.2, -1.0));
        assert!(segment_crosses(above, below, tri));
        assert!(!segment_crosses(above, DVec3::new(0.2, 0.2, 0.5), tri));
        assert!(!segment_crosses(
            DVec3::new(2.0, 2.0, 1.0),
            DVec3::new(2.0, 2.0, -1.0),
            tri
        ));
        // Starting on the triangle itself is not crossing it.
        assert!(!segment_crosses(DVec3::new(0.2, 0.2, 0.0), above, tri));
        // An edge counts.
        assert!(segment_crosses(
            DVec3::new(0.5, 0.0, 1.0),
            DVec3::new(0.5, 0.0, -1.0),
            tri
        ));
    }
}
