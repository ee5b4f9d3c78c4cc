//! A leaf's triangles (at most three) stored lane by lane, so that one pass of 4-wide
//! arithmetic tests all of them: the watertight test of
//! [`Triangle::intersect`](crate::geometry::Triangle::intersect) with the
//! same IEEE operations in the same order on each lane (no fused multiply-add), so each
//! triangle's answer is the one-triangle test's, bit for bit, on every machine.
//!
//! A block is 28 floats (112 bytes): for each axis `a` and vertex `v`, the three triangles'
//! coordinates at `3 (3a + v)`, and the index of the block's first triangle (in leaf order) in
//! the last float's bits. The lanes of one axis and vertex are read with one unaligned 4-float
//! load; the fourth lane, the next group's first float (or the index), is never used.

use glam::{BVec4A, Vec3A, Vec4};

use crate::geometry::{PreparedRay, gamma};

/// A leaf's triangles in lanes (module doc).
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(16))]
pub struct TriangleBlock {
    f: [f32; 28],
}

/// The triangles of a block one pass found hit: a bit per lane, and each lane's distance and
/// barycentrics.
#[derive(Clone, Copy, Debug)]
pub struct BlockHits {
    mask: u32,
    t: Vec4,
    b: [Vec4; 3],
}

impl BlockHits {
    const NONE: BlockHits = BlockHits {
        mask: 0,
        t: Vec4::ZERO,
        b: [Vec4::ZERO; 3],
    };

    /// Lane `k`'s distance and barycentrics (a hit within the range the block was tested
    /// with, if its bit is set).
    #[inline(always)]
    pub fn hit(&self, k: usize) -> (f32, [f32; 3]) {
        (self.t[k], [self.b[0][k], self.b[1][k], self.b[2][k]])
    }

    /// The lanes hit, in order.
    #[inline(always)]
    pub fn lanes(&self) -> impl Iterator<Item = usize> {
        let mut mask = self.mask;
        std::iter::from_fn(move || {
            (mask != 0).then(|| {
                let k = mask.trailing_zeros() as usize;
                mask &= mask - 1;
                k
            })
        })
    }
}

impl TriangleBlock {
    /// The block of `tris` (one to three, each its three vertices), whose first is triangle
    /// `first` in leaf order.
    pub fn new(tris: &[[Vec3A; 3]], first: u32) -> TriangleBlock {
        assert!((1..=3).contains(&tris.len()), "a leaf of {}", tris.len());
        let mut f = [0.0; 28];
        for lane in 0..3 {
            // Empty lanes repeat the first triangle: they are masked, but keep the
            // arithmetic on them ordinary.
            let t = tris.get(lane).unwrap_or(&tris[0]);
            for axis in 0..3 {
                for v in 0..3 {
                    f[3 * (3 * axis + v) + lane] = t[v][axis];
                }
            }
        }
        f[27] = f32::from_bits(first);
        TriangleBlock { f }
    }

    /// The index of the block's first triangle in leaf order.
    #[inline(always)]
    pub fn first(&self) -> u32 {
        self.f[27].to_bits()
    }

    /// The block's box: the smallest and largest coordinate per axis of its triangles'
    /// vertices (empty lanes repeat the first triangle, so all three lanes count).
    pub fn bounds(&self) -> (Vec3A, Vec3A) {
        let axis = |a: usize| {
            let (v0, v1, v2) = (self.lanes(a, 0), self.lanes(a, 1), self.lanes(a, 2));
            let (lo, hi) = (v0.min(v1).min(v2), v0.max(v1).max(v2));
            (lo.x.min(lo.y).min(lo.z), hi.x.max(hi.y).max(hi.z))
        };
        let ((x0, x1), (y0, y1), (z0, z1)) = (axis(0), axis(1), axis(2));
        (Vec3A::new(x0, y0, z0), Vec3A::new(x1, y1, z1))
    }

    /// Axis `axis` of vertex `v` of every lane.
    #[inline(always)]
    fn lanes(&self, axis: usize, v: usize) -> Vec4 {
        assert!(axis < 3 && v < 3);
        let k = 3 * (3 * axis + v);
        // SAFETY: `k + 4 <= 28` for `axis, v < 3`; the load needs no alignment.
        let lanes = unsafe { self.f.as_ptr().add(k).cast::<[f32; 4]>().read_unaligned() };
        Vec4::from_array(lanes)
    }

    /// The watertight test of the block's first `count` triangles over `(0, t_max)`: which
    /// are hit. Where an edge function of a lane is exactly zero, that lane's edges are
    /// recomputed in double precision, as the one-triangle test does.
    #[cfg_attr(not(feature = "profile-split"), inline(always))]
    #[cfg_attr(feature = "profile-split", inline(never))]
    pub fn intersect(&self, ray: &PreparedRay, t_max: f32, count: usize) -> BlockHits {
        let valid = (1u32 << count) - 1;
        let [ox, oy, oz] = ray.origin_permuted;
        let (sx, sy, sz) = (
            Vec4::splat(ray.sx),
            Vec4::splat(ray.sy),
            Vec4::splat(ray.sz),
        );
        let vertex = |v: usize| {
            let x = self.lanes(ray.kx, v) - Vec4::splat(ox);
            let y = self.lanes(ray.ky, v) - Vec4::splat(oy);
            let z = self.lanes(ray.kz, v) - Vec4::splat(oz);
            (x + sx * z, y + sy * z, z * sz)
        };
        let (px0, py0, z0) = vertex(0);
        let (px1, py1, z1) = vertex(1);
        let (px2, py2, z2) = vertex(2);
        let mut e0 = px1 * py2 - py1 * px2;
        let mut e1 = px2 * py0 - py2 * px0;
        let mut e2 = px0 * py1 - py0 * px1;
        let zero = Vec4::ZERO;
        let any_zero = (e0.cmpeq(zero) | e1.cmpeq(zero) | e2.cmpeq(zero)).bitmask() & valid;
        if any_zero != 0 {
            let p = [px0, px1, px2].map(|v| v.to_array());
            let q = [py0, py1, py2].map(|v| v.to_array());
            (e0, e1, e2) = edges_in_f64(any_zero, p, q, [e0, e1, e2].map(|v| v.to_array()));
        }
        let negative = e0.cmplt(zero) | e1.cmplt(zero) | e2.cmplt(zero);
        let positive = e0.cmpgt(zero) | e1.cmpgt(zero) | e2.cmpgt(zero);
        // Edge functions of both signs: the ray passes beside the triangle. Most tests end
        // here, before the distance is computed.
        let beside = negative & positive;
        if !beside.bitmask() & valid == 0 {
            return BlockHits::NONE;
        }
        let det = e0 + e1 + e2;
        let t_scaled = e0 * z0 + e1 * z1 + e2 * z2;
        let range = Vec4::splat(t_max) * det;
        let out_below = det.cmplt(zero) & (t_scaled.cmpge(zero) | t_scaled.cmplt(range));
        let out_above = det.cmpgt(zero) & (t_scaled.cmple(zero) | t_scaled.cmpgt(range));
        let rejected = beside | det.cmpeq(zero) | out_below | out_above;
        if !rejected.bitmask() & valid == 0 {
            return BlockHits::NONE;
        }
        let inv_det = Vec4::ONE / det;
        let t = t_scaled * inv_det;
        let max_zt = z0.abs().max(z1.abs()).max(z2.abs());
        let max_xt = px0.abs().max(px1.abs()).max(px2.abs());
        let max_yt = py0.abs().max(py1.abs()).max(py2.abs());
        let g = |n| Vec4::splat(gamma(n));
        let delta_z = g(3) * max_zt;
        let delta_x = g(5) * (max_xt + max_zt);
        let delta_y = g(5) * (max_yt + max_zt);
        let delta_e =
            Vec4::splat(2.0) * (g(2) * max_xt * max_yt + delta_y * max_xt + delta_x * max_yt);
        let max_e = e0.abs().max(e1.abs()).max(e2.abs());
        let delta_t = Vec4::splat(3.0)
            * (g(3) * max_e * max_zt + delta_e * max_zt + delta_z * max_e)
            * inv_det.abs();
        let hit: BVec4A = !(rejected | t.cmple(delta_t) | !t.cmplt(Vec4::splat(t_max)));
        BlockHits {
            mask: hit.bitmask() & valid,
            t,
            b: [e0 * inv_det, e1 * inv_det, e2 * inv_det],
        }
    }
}

/// The edge functions of the lanes in `lanes` recomputed in double precision from the
/// vertices' transformed `x` (`p[v]`) and `y` (`q[v]`), as the one-triangle test does where one
/// of a triangle's edges is exactly zero in single precision; `e` is kept in the other lanes.
#[cold]
#[inline(never)]
fn edges_in_f64(
    lanes: u32,
    p: [[f32; 4]; 3],
    q: [[f32; 4]; 3],
    mut e: [[f32; 4]; 3],
) -> (Vec4, Vec4, Vec4) {
    let edge =
        |ax: f32, by: f32, ay: f32, bx: f32| (ax as f64 * by as f64 - ay as f64 * bx as f64) as f32;
    for k in 0..4 {
        if lanes & (1 << k) != 0 {
            e[0][k] = edge(p[1][k], q[2][k], q[1][k], p[2][k]);
            e[1][k] = edge(p[2][k], q[0][k], q[2][k], p[0][k]);
            e[2][k] = edge(p[0][k], q[1][k], q[0][k], p[1][k]);
        }
    }
    (
        Vec4::from_array(e[0]),
        Vec4::from_array(e[1]),
        Vec4::from_array(e[2]),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Triangle;
    use glam::vec3a;

    /// Blocks of one to three triangles — random, degenerate, and axis-aligned ones on a grid
    /// that rays along the axes meet exactly at a vertex or an edge (edge functions exactly
    /// zero, the double-precision case) — against rays from everywhere, over the whole line
    /// and over short ranges: each lane's answer is the one-triangle test's, bit for bit.
    #[test]
    fn each_lane_is_the_one_triangle_test_bit_for_bit() {
        let mut next = crate::bvh::lcg(0x0b10_c4ed);
        let mut v = |scale: f32| vec3a(next(), next(), next()) * 2.0 * scale - scale;
        let (mut lanes_hit, mut exact_zero_cases, mut tested) = (0, 0, 0);
        for case in 0..6000 {
            let grid = case % 3 == 0;
            let tri = |v: &mut dyn FnMut(f32) -> Vec3A| -> [Vec3A; 3] {
                if grid {
                    // Integer corners: rays along an axis through integer points hit them
                    // exactly at a vertex or along an edge.
                    let r = |x: f32| (x * 2.0).round();
                    let c = v(1.0);
                    let (a, b) = (v(1.0), v(1.0));
                    [c.map(r), a.map(r), b.map(r)]
                } else if case % 7 == 1 {
                    let a = v(1.0);
                    [a, a, v(1.0)]
                } else {
                    [v(1.0), v(1.0), v(1.0)]
                }
            };
            let count = 1 + case % 3;
            let tris: Vec<[Vec3A; 3]> = (0..count).map(|_| tri(&mut v)).collect();
            let block = TriangleBlock::new(&tris, 7);
            assert_eq!(block.first(), 7);
            let corners = tris.iter().flatten();
            let lo = corners.clone().fold(Vec3A::INFINITY, |a, &c| a.min(c));
            let hi = corners.fold(Vec3A::NEG_INFINITY, |a, &c| a.max(c));
            assert_eq!(block.bounds(), (lo, hi), "case {case}: the block's box");
            let (origin, dir) = if grid {
                let axis = case % 9 / 3;
                let mut o = v(2.0).map(|x| x.round());
                o[axis] = -5.0;
                let mut d = Vec3A::ZERO;
                d[axis] = if case % 2 == 0 { 1.0 } else { -1.0 };
                if d[axis] < 0.0 {
                    o[axis] = 5.0;
                }
                (o, d)
            } else {
                let o = v(3.0);
                let target = tris[case % count][0] * 0.5 + v(0.5);
                (o, (target - o).normalize())
            };
            let ray = PreparedRay::new(origin, dir);
            for t_max in [f32::INFINITY, 4.5, 0.5] {
                let hits = block.intersect(&ray, t_max, count);
                for (lane, t) in tris.iter().enumerate() {
                    let one_triangle = Triangle::new(t[0], t[1], t[2]);
                    let one = one_triangle.intersect(&ray, t_max);
                    tested += 1;
                    assert_eq!(
                        hits.mask >> lane & 1 == 1,
                        one.is_some(),
                        "case {case} lane {lane} t_max {t_max}"
                    );
                    let Some(one) = one else { continue };
                    lanes_hit += 1;
                    let (t, b) = hits.hit(lane);
                    assert_eq!(t.to_bits(), one.t.to_bits(), "case {case} lane {lane}");
                    assert_eq!(b.map(f32::to_bits), one.b.map(f32::to_bits), "case {case}");
                    if grid && b.contains(&0.0) {
                        exact_zero_cases += 1;
                    }
                }
                assert_eq!(
                    hits.mask >> count,
                    0,
                    "no lane beyond the block's triangles"
                );
            }
        }
        // The cases the test is for happened.
        assert!(lanes_hit > 1000, "{lanes_hit} hits of {tested}");
        assert!(
            exact_zero_cases > 50,
            "{exact_zero_cases} hits on an edge or vertex"
        );
    }
}
