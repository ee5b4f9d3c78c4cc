//! The visibility tests the renderer's is measured against: the normal offset others use, and
//! the exact reference. Behind the `testing` feature (and `cfg(test)`): no shipped code uses them.

use glam::{DVec3, Vec3A};
use tessera_job::PathStats;

use crate::integrator::surface::SurfacePoint;
use crate::integrator::visibility::Visibility;
use crate::light::{Emitter, EmitterSample};
use crate::scene::Scene;

/// The common alternative to error-bound offsets, kept to measure what it costs: the origin
/// moved along the geometric normal by `(1 + max|p|) · epsilon` toward the side the ray leaves
/// on, the target not moved, the ray stopped `shadow_epsilon` of its length short. Near a
/// concave crease the moved origin can pass the neighbouring triangle, and light leaks.
#[derive(Clone, Copy, Debug)]
pub struct NormalOffsetVisibility {
    pub epsilon: f32,
    pub shadow_epsilon: f32,
}

impl NormalOffsetVisibility {
    /// Mitsuba 3's values (`Interaction::offset_p`, `spawn_ray_to`): `RayEpsilon = 1500 · 2⁻²⁴`
    /// and `ShadowEpsilon = 10 · RayEpsilon`.
    pub const MITSUBA: NormalOffsetVisibility = NormalOffsetVisibility {
        epsilon: 1500.0 / 16_777_216.0,
        shadow_epsilon: 15000.0 / 16_777_216.0,
    };
}

impl Visibility for NormalOffsetVisibility {
    fn occluded(
        &self,
        scene: &Scene,
        sp: &SurfacePoint,
        r: &EmitterSample,
        _emitter: &Emitter,
        wi: Vec3A,
        stats: &mut PathStats,
    ) -> bool {
        stats.rays += 1;
        let mag = (1.0 + sp.p.abs().max_element()) * self.epsilon;
        let from = sp.p + sp.n * mag.copysign(sp.n.dot(wi));
        let d = r.p - from;
        let len = d.length();
        !(len > 0.0) || scene.occluded(from, d / len, len * (1.0 - self.shadow_epsilon))
    }
}

/// The reference: the exact points (the barycentric combinations, in f64, of the triangles'
/// vertices) joined by a segment tested in f64 against every triangle but the two it joins.
/// A triangle counts as a blocker if the segment crosses it strictly inside `(ε, 1 − ε)` of its
/// length with `ε` = 1e-9, closed edges included; cut-outs are not passed through (it is a
/// reference for opaque geometry). Candidates are culled by a bounding-box tree
/// of its own (in f64, boxes padded, so culling never drops a blocker; a test compares it with
/// the brute force over every triangle); nothing of the renderer's BVH or triangle test is used.
pub struct ExactVisibility {
    /// Triangle vertices in f64, by mesh index.
    tris: Vec<[DVec3; 3]>,
    nodes: Vec<BoxNode>,
    /// Triangle indices in leaf order.
    order: Vec<u32>,
}

#[derive(Clone, Copy, Debug)]
struct BoxNode {
    lo: DVec3,
    hi: DVec3,
    /// A leaf: `order[first..first + count]`; an inner node (count 0): children `first` and
    /// `first + 1`.
    first: u32,
    count: u32,
}

impl ExactVisibility {
    pub fn new(scene: &Scene) -> ExactVisibility {
        let tris: Vec<[DVec3; 3]> = (0..scene.triangle_count())
            .map(|t| {
                scene
                    .mesh
                    .vertices(t)
                    .map(|v| DVec3::from(glam::Vec3::from(v)))
            })
            .collect();
        let mut order: Vec<u32> = (0..tris.len() as u32).collect();
        let mut nodes = vec![BoxNode {
            lo: DVec3::ZERO,
            hi: DVec3::ZERO,
            first: 0,
            count: 0,
        }];
        if !tris.is_empty() {
            build_boxes(&tris, &mut order, 0, 0, tris.len(), &mut nodes);
        }
        ExactVisibility { tris, nodes, order }
    }

    /// The exact point with barycentrics `b` on triangle `t`.
    pub fn point(&self, t: u32, b: [f32; 3]) -> DVec3 {
        let v = self.tris[t as usize];
        v[0] * b[0] as f64 + v[1] * b[1] as f64 + v[2] * b[2] as f64
    }

    /// The triangle (other than `from` and `to`) nearest to `from` that blocks the segment
    /// from the point with barycentrics `b_from` on triangle `from` to the point `b_to` on
    /// triangle `to`, if any.
    pub fn blocker(&self, from: u32, b_from: [f32; 3], to: u32, b_to: [f32; 3]) -> Option<u32> {
        let (p, r) = (self.point(from, b_from), self.point(to, b_to));
        if self.tris.is_empty() {
            return None;
        }
        let d = r - p;
        let mut nearest: Option<(f64, u32)> = None;
        let mut stack = vec![0usize];
        while let Some(i) = stack.pop() {
            let n = self.nodes[i];
            if !segment_meets_box(p, d, n.lo, n.hi) {
                continue;
            }
            if n.count == 0 {
                stack.push(n.first as usize);
                stack.push(n.first as usize + 1);
                continue;
            }
            for &t in &self.order[n.first as usize..(n.first + n.count) as usize] {
                if t == from || t == to {
                    continue;
                }
                if let Some(at) = segment_crossing(p, r, self.tris[t as usize])
                    && nearest.is_none_or(|(best, _)| at < best)
                {
                    nearest = Some((at, t));
                }
            }
        }
        nearest.map(|(_, t)| t)
    }

    /// [`blocker`](Self::blocker) by testing every triangle, in mesh order (the culling's
    /// reference).
    pub fn blocker_brute_force(
        &self,
        from: u32,
        b_from: [f32; 3],
        to: u32,
        b_to: [f32; 3],
    ) -> Option<u32> {
        let (p, r) = (self.point(from, b_from), self.point(to, b_to));
        (0..self.tris.len() as u32)
            .filter(|&t| t != from && t != to)
            .find(|&t| segment_crosses(p, r, self.tris[t as usize]))
    }
}

/// Build the subtree over `order[begin..end]` into `nodes[at]`: median split along the widest
/// axis of the centroids, leaves of at most 4 triangles; boxes padded by a relative 1e-9.
fn build_boxes(
    tris: &[[DVec3; 3]],
    order: &mut [u32],
    at: usize,
    begin: usize,
    end: usize,
    nodes: &mut Vec<BoxNode>,
) {
    let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
    for &t in &order[begin..end] {
        for v in tris[t as usize] {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    let pad = (lo.abs().max(hi.abs()).max_element() + 1.0) * 1e-9;
    nodes[at].lo = lo - pad;
    nodes[at].hi = hi + pad;
    if end - begin <= 4 {
        nodes[at].first = begin as u32;
        nodes[at].count = (end - begin) as u32;
        return;
    }
    let centroid = |t: u32| -> DVec3 {
        let v = tris[t as usize];
        (v[0] + v[1] + v[2]) / 3.0
    };
    let extent = hi - lo;
    let axis = if extent.x >= extent.y && extent.x >= extent.z {
        0
    } else if extent.y >= extent.z {
        1
    } else {
        2
    };
    let mid = (begin + end) / 2;
    order[begin..end].select_nth_unstable_by(mid - begin, |a, b| {
        centroid(*a)[axis].total_cmp(&centroid(*b)[axis])
    });
    let first = nodes.len();
    let blank = nodes[at];
    nodes.push(blank);
    nodes.push(blank);
    nodes[at].first = first as u32;
    nodes[at].count = 0;
    build_boxes(tris, order, first, begin, mid, nodes);
    build_boxes(tris, order, first + 1, mid, end, nodes);
}

/// Whether the segment `p + t d`, `t` in [0, 1], meets the box `[lo, hi]` (slab test in f64).
fn segment_meets_box(p: DVec3, d: DVec3, lo: DVec3, hi: DVec3) -> bool {
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for axis in 0..3 {
        if d[axis] == 0.0 {
            if p[axis] < lo[axis] || p[axis] > hi[axis] {
                return false;
            }
            continue;
        }
        let (a, b) = (
            (lo[axis] - p[axis]) / d[axis],
            (hi[axis] - p[axis]) / d[axis],
        );
        t0 = t0.max(a.min(b));
        t1 = t1.min(a.max(b));
        if t0 > t1 {
            return false;
        }
    }
    true
}

impl Visibility for ExactVisibility {
    fn occluded(
        &self,
        _scene: &Scene,
        sp: &SurfacePoint,
        r: &EmitterSample,
        emitter: &Emitter,
        _wi: Vec3A,
        stats: &mut PathStats,
    ) -> bool {
        stats.rays += 1;
        self.blocker(sp.prim, sp.b, emitter.triangle, r.b).is_some()
    }
}

/// Whether the segment `p → r` crosses triangle `v` at a parameter in `(ε, 1 − ε)`
/// (Möller–Trumbore in f64, edges closed).
pub fn segment_crosses(p: DVec3, r: DVec3, v: [DVec3; 3]) -> bool {
    segment_crossing(p, r, v).is_some()
}

/// The parameter in `(ε, 1 − ε)` at which the segment `p → r` crosses triangle `v`, if it
/// does, with `ε` = 1e-9 (Möller–Trumbore in f64, edges closed).
pub fn segment_crossing(p: DVec3, r: DVec3, v: [DVec3; 3]) -> Option<f64> {
    const EPS: f64 = 1e-9;
    let d = r - p;
    let e1 = v[1] - v[0];
    let e2 = v[2] - v[0];
    let pvec = d.cross(e2);
    let det = e1.dot(pvec);
    if det == 0.0 {
        return None;
    }
    let inv = 1.0 / det;
    let tvec = p - v[0];
    let u = tvec.dot(pvec) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let qvec = tvec.cross(e1);
    let w = d.dot(qvec) * inv;
    if w < 0.0 || u + w > 1.0 {
        return None;
    }
    let t = e2.dot(qvec) * inv;
    (t > EPS && t < 1.0 - EPS).then_some(t)
}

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
