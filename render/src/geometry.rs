//! Triangles: the watertight ray–triangle test, the hit point with its floating-point error
//! bound, the robust ray-origin offset, and uniform sampling of a point on a triangle.
//!
//! The intersection and the error bounds follow pbrt-v4 (`Triangle::Intersect`,
//! `Interaction::OffsetRayOrigin`): Woop, Benthin and Wald's watertight test, with the edge
//! functions computed in double precision so that a shared edge is never crossed by a ray that
//! misses both of its triangles, and a conservative bound on the rounding error of the hit point
//! so that a ray leaving a surface never hits that surface again, at any scene scale.

use glam::{BVec3A, Vec3A, Vec3Swizzles};
use tessera_scene::unfused::cross;

/// `γ(n) = n ε / (1 − n ε)`, with `ε` half an ulp of 1: the bound on the relative rounding error
/// of `n` chained floating-point operations (pbrt-v4, section 6.8).
#[inline]
pub fn gamma(n: i32) -> f32 {
    let e = f32::EPSILON * 0.5;
    (n as f32 * e) / (1.0 - n as f32 * e)
}

/// The smallest float greater than `v` (for finite `v`).
#[inline]
pub fn next_float_up(v: f32) -> f32 {
    if v.is_infinite() && v > 0.0 {
        return v;
    }
    let v = if v == -0.0 { 0.0 } else { v };
    let bits = v.to_bits();
    let bits = if v >= 0.0 { bits + 1 } else { bits - 1 };
    f32::from_bits(bits)
}

/// The largest float smaller than `v` (for finite `v`).
#[inline]
pub fn next_float_down(v: f32) -> f32 {
    if v.is_infinite() && v < 0.0 {
        return v;
    }
    let v = if v == 0.0 { -0.0 } else { v };
    let bits = v.to_bits();
    let bits = if v > 0.0 { bits - 1 } else { bits + 1 };
    f32::from_bits(bits)
}

/// A triangle's three vertices, in the order of the OBJ face (counter-clockwise seen from the
/// side its geometric normal points to).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Triangle {
    pub p: [Vec3A; 3],
}

/// Where a ray meets a triangle: the distance along the ray and the barycentric weights of the
/// three vertices.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriangleHit {
    pub t: f32,
    pub b: [f32; 3],
}

/// A ray with the per-ray constants of the watertight test precomputed (the axis permutation and
/// the shear that maps the direction to +z).
#[derive(Clone, Copy, Debug)]
pub struct PreparedRay {
    pub origin: Vec3A,
    pub direction: Vec3A,
    /// The origin's coordinates in the permuted order (kx, ky, kz).
    pub(crate) origin_permuted: [f32; 3],
    pub(crate) kx: usize,
    pub(crate) ky: usize,
    pub(crate) kz: usize,
    pub(crate) sx: f32,
    pub(crate) sy: f32,
    pub(crate) sz: f32,
}

impl PreparedRay {
    /// `direction` need not be normalised; distances `t` are in units of its length.
    #[inline(always)]
    pub fn new(origin: Vec3A, direction: Vec3A) -> Self {
        // kz: the axis of the direction's largest magnitude (ties to the later axis), chosen
        // and applied without branches (bounce rays' axes are random).
        let a = direction.abs();
        let x_largest = a.x > a.y && a.x > a.z;
        let y_largest = !(a.x > a.y) && a.y > a.z;
        let kz = if x_largest {
            0
        } else if y_largest {
            1
        } else {
            2
        };
        // (kx, ky, kz): (1, 2, 0), (2, 0, 1) or (0, 1, 2).
        let permute = |v: Vec3A| {
            Vec3A::select(
                BVec3A::splat(x_largest),
                v.yzx(),
                Vec3A::select(BVec3A::splat(y_largest), v.zxy(), v),
            )
        };
        let d = permute(direction);
        // `(−d_x / d_z, −d_y / d_z, 1 / d_z)`: three IEEE divisions, in one instruction.
        let s = Vec3A::new(-d.x, -d.y, 1.0) / Vec3A::splat(d.z);
        PreparedRay {
            origin,
            direction,
            origin_permuted: permute(origin).to_array(),
            kx: [1, 2, 0][kz],
            ky: [2, 0, 1][kz],
            kz,
            sx: s.x,
            sy: s.y,
            sz: s.z,
        }
    }

    /// The point at distance `t`.
    #[inline]
    pub fn at(&self, t: f32) -> Vec3A {
        self.origin + self.direction * t
    }
}

impl Triangle {
    pub fn new(a: Vec3A, b: Vec3A, c: Vec3A) -> Self {
        Triangle { p: [a, b, c] }
    }

    /// `(b − a) × (c − a)`: its direction is the geometric normal, its length twice the area.
    #[inline]
    pub fn cross(&self) -> Vec3A {
        cross(self.p[1] - self.p[0], self.p[2] - self.p[0])
    }

    pub fn area(&self) -> f32 {
        0.5 * self.cross().length()
    }

    /// The unit geometric normal (counter-clockwise winding), or `None` if the triangle has no
    /// area in single precision.
    pub fn normal(&self) -> Option<Vec3A> {
        let n = self.cross();
        let len = n.length();
        (len > 0.0 && len.is_finite()).then(|| n / len)
    }

    pub fn centroid(&self) -> Vec3A {
        (self.p[0] + self.p[1] + self.p[2]) / 3.0
    }

    /// The watertight test: the closest intersection with `0 < t < t_max`, or `None`.
    /// A ray through a shared edge or vertex hits at least one of the triangles that share it.
    #[inline]
    pub fn intersect(&self, ray: &PreparedRay, t_max: f32) -> Option<TriangleHit> {
        let (kx, ky, kz) = (ray.kx, ray.ky, ray.kz);
        // Transform the vertices to the ray's coordinate system: origin at the ray's origin,
        // the direction along +z.
        let mut pt = [[0.0f32; 3]; 3];
        for (i, v) in self.p.iter().enumerate() {
            let q = *v - ray.origin;
            let (x, y, z) = (q[kx], q[ky], q[kz]);
            pt[i] = [x + ray.sx * z, y + ray.sy * z, z];
        }
        // Edge functions. A shared edge's function is computed from the same transformed
        // vertices in both triangles, with opposite signs exactly; where one is exactly zero
        // (the ray meets an edge or vertex) it is redone in double precision, where the
        // products of two floats are exact, so its sign is decided consistently.
        let edge = |a: [f32; 3], b: [f32; 3]| -> f32 { a[0] * b[1] - a[1] * b[0] };
        let edge_f64 = |a: [f32; 3], b: [f32; 3]| -> f32 {
            (a[0] as f64 * b[1] as f64 - a[1] as f64 * b[0] as f64) as f32
        };
        let (mut e0, mut e1, mut e2) = (edge(pt[1], pt[2]), edge(pt[2], pt[0]), edge(pt[0], pt[1]));
        if e0 == 0.0 || e1 == 0.0 || e2 == 0.0 {
            (e0, e1, e2) = (
                edge_f64(pt[1], pt[2]),
                edge_f64(pt[2], pt[0]),
                edge_f64(pt[0], pt[1]),
            );
        }
        let z = [pt[0][2] * ray.sz, pt[1][2] * ray.sz, pt[2][2] * ray.sz];
        let max_xt = pt[0][0].abs().max(pt[1][0].abs()).max(pt[2][0].abs());
        let max_yt = pt[0][1].abs().max(pt[1][1].abs()).max(pt[2][1].abs());
        hit_from_edges([e0, e1, e2], z, max_xt, max_yt, t_max)
    }

    /// The point with barycentric weights `b` and a conservative bound on the absolute rounding
    /// error of each of its coordinates. `n_ops` is the γ index of the computation that produced
    /// `b` (7 for an intersection, 6 for a sampled point; pbrt-v4's bounds).
    pub fn point_with_error(&self, b: [f32; 3], n_ops: i32) -> (Vec3A, Vec3A) {
        let w0 = self.p[0] * b[0];
        let w1 = self.p[1] * b[1];
        let w2 = self.p[2] * b[2];
        let p = w0 + w1 + w2;
        let err = (w0.abs() + w1.abs() + w2.abs()) * gamma(n_ops);
        (p, err)
    }

    /// The barycentrics of a uniform point on the triangle from `u` in [0,1)²:
    /// `(1 − s, s(1 − u₂), s u₂)` with `s = √u₁`.
    #[inline]
    pub fn uniform_barycentrics(&self, u: (f32, f32)) -> [f32; 3] {
        let s = u.0.sqrt();
        [1.0 - s, s * (1.0 - u.1), s * u.1]
    }

    /// A uniform point on the triangle from `u` in [0,1)² (see
    /// [`uniform_barycentrics`](Self::uniform_barycentrics)), with its error bound. Its density
    /// is `1 / area` per unit area.
    pub fn sample_uniform(&self, u: (f32, f32)) -> (Vec3A, Vec3A) {
        self.point_with_error(self.uniform_barycentrics(u), 6)
    }
}

/// The end of the watertight test (the BVH's leaf blocks repeat it lane by lane): from the edge functions `e`, the
/// vertices' scaled z in ray space and the largest |x|, |y| of the transformed vertices, the
/// hit with `0 < t < t_max` — `t` conservatively positive given the rounding error of
/// everything before it (pbrt-v4, section 6.8.7) — or `None`.
#[inline]
fn hit_from_edges(
    e: [f32; 3],
    z: [f32; 3],
    max_xt: f32,
    max_yt: f32,
    t_max: f32,
) -> Option<TriangleHit> {
    let [e0, e1, e2] = e;
    if (e0 < 0.0 || e1 < 0.0 || e2 < 0.0) && (e0 > 0.0 || e1 > 0.0 || e2 > 0.0) {
        return None;
    }
    let det = e0 + e1 + e2;
    if det == 0.0 {
        return None;
    }
    let t_scaled = e0 * z[0] + e1 * z[1] + e2 * z[2];
    if !scaled_distance_in_range(t_scaled, det, t_max) {
        return None;
    }
    let inv_det = 1.0 / det;
    let t = t_scaled * inv_det;
    let max_zt = z[0].abs().max(z[1].abs()).max(z[2].abs());
    let delta_z = gamma(3) * max_zt;
    let delta_x = gamma(5) * (max_xt + max_zt);
    let delta_y = gamma(5) * (max_yt + max_zt);
    let delta_e = 2.0 * (gamma(2) * max_xt * max_yt + delta_y * max_xt + delta_x * max_yt);
    let max_e = e0.abs().max(e1.abs()).max(e2.abs());
    let delta_t =
        3.0 * (gamma(3) * max_e * max_zt + delta_e * max_zt + delta_z * max_e) * inv_det.abs();
    if t <= delta_t || !(t < t_max) {
        return None;
    }
    Some(TriangleHit {
        t,
        b: [e0 * inv_det, e1 * inv_det, e2 * inv_det],
    })
}

/// Whether the scaled distance `t_scaled = t · det` of a hit (`det ≠ 0`) lies in `(0, t_max)`,
/// compared without dividing: the watertight test's range check.
#[inline]
pub(crate) fn scaled_distance_in_range(t_scaled: f32, det: f32, t_max: f32) -> bool {
    if det < 0.0 && (t_scaled >= 0.0 || t_scaled < t_max * det) {
        return false;
    }
    !(det > 0.0 && (t_scaled <= 0.0 || t_scaled > t_max * det))
}

/// Move a ray origin `p` (with coordinate error bound `p_error`) off its surface (unit normal
/// `n`) to the side that `w` points to, far enough that the error bound cannot put it back on
/// the surface, and round away from it (pbrt-v4's `OffsetRayOrigin`).
#[inline]
pub fn offset_ray_origin(p: Vec3A, p_error: Vec3A, n: Vec3A, w: Vec3A) -> Vec3A {
    let d = n.abs().dot(p_error);
    let mut offset = n * d;
    if w.dot(n) < 0.0 {
        offset = -offset;
    }
    round_away(p + offset, offset)
}

/// Each component of `po` stepped to the next float up where `offset`'s is positive, down where
/// it is negative ([`next_float_up`], [`next_float_down`]).
#[cfg(not(target_arch = "x86_64"))]
#[inline]
fn round_away(mut po: Vec3A, offset: Vec3A) -> Vec3A {
    for i in 0..3 {
        if offset[i] > 0.0 {
            po[i] = next_float_up(po[i]);
        } else if offset[i] < 0.0 {
            po[i] = next_float_down(po[i]);
        }
    }
    po
}

/// The same, in the lanes of SSE2 (every x86-64 CPU has it), without branches: the offset's
/// sign is random across rays, and the per-component branches were a seventh of the Cornell
/// box's mispredictions.
#[cfg(target_arch = "x86_64")]
#[inline]
fn round_away(po: Vec3A, offset: Vec3A) -> Vec3A {
    use std::arch::x86_64::*;
    #[inline(always)]
    fn select(mask: __m128i, a: __m128i, b: __m128i) -> __m128i {
        // SAFETY: SSE2 is part of x86-64.
        unsafe { _mm_or_si128(_mm_and_si128(mask, a), _mm_andnot_si128(mask, b)) }
    }
    // SAFETY: SSE2 is part of x86-64.
    unsafe {
        let (v, o): (__m128, __m128) = (po.into(), offset.into());
        let zero = _mm_setzero_ps();
        let bits = _mm_castps_si128(v);
        let at_zero = _mm_castps_si128(_mm_cmpeq_ps(v, zero));
        // Up: the bits +1 above zero, −1 below it (and for NaN); from ±0, the least positive
        // float; +∞ stays. Down: the opposite steps; from ±0, the least negative float; −∞ stays.
        let above = _mm_castps_si128(_mm_cmpgt_ps(v, zero));
        let step = select(above, _mm_set1_epi32(1), _mm_set1_epi32(-1));
        let up = select(at_zero, _mm_set1_epi32(1), _mm_add_epi32(bits, step));
        let up = select(
            _mm_castps_si128(_mm_cmpeq_ps(v, _mm_set1_ps(f32::INFINITY))),
            bits,
            up,
        );
        let down = select(
            at_zero,
            _mm_set1_epi32(0x8000_0001_u32 as i32),
            _mm_sub_epi32(bits, step),
        );
        let down = select(
            _mm_castps_si128(_mm_cmpeq_ps(v, _mm_set1_ps(f32::NEG_INFINITY))),
            bits,
            down,
        );
        let r = select(
            _mm_castps_si128(_mm_cmpgt_ps(o, zero)),
            up,
            select(_mm_castps_si128(_mm_cmplt_ps(o, zero)), down, bits),
        );
        Vec3A::from(_mm_castsi128_ps(r))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::vec3a;

    /// The branch-free rounding of an offset ray origin is the component-by-component one of
    /// its definition, bit for bit: zeros of both signs, infinities, NaN, denormals, the
    /// largest floats and random values, under offsets of each sign and zero.
    #[test]
    fn round_away_is_next_float_by_component() {
        let reference = |po: Vec3A, offset: Vec3A| {
            let mut r = po;
            for i in 0..3 {
                if offset[i] > 0.0 {
                    r[i] = next_float_up(po[i]);
                } else if offset[i] < 0.0 {
                    r[i] = next_float_down(po[i]);
                }
            }
            r.to_array().map(f32::to_bits)
        };
        let mut values = vec![
            0.0,
            -0.0,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            -f32::NAN,
            f32::MIN_POSITIVE,
            -f32::MIN_POSITIVE,
            f32::from_bits(1),
            f32::from_bits(0x8000_0001),
            f32::MAX,
            f32::MIN,
            1.0,
            -1.0,
        ];
        values.extend((0..3000u64).map(|k| f32::from_bits(crate::sampler::mix64(k) as u32)));
        let offsets = [1e-6, -1e-6, 0.0, -0.0, f32::NAN];
        for (k, &x) in values.iter().enumerate() {
            let y = values[(k * 7 + 3) % values.len()];
            let z = values[(k * 13 + 5) % values.len()];
            let po = vec3a(x, y, z);
            for &a in &offsets {
                for &b in &offsets {
                    for &c in &offsets {
                        let offset = vec3a(a, b, c);
                        let got = round_away(po, offset).to_array().map(f32::to_bits);
                        assert_eq!(got, reference(po, offset), "{po:?} {offset:?}");
                    }
                }
            }
        }
    }

    /// The branch-free ray set-up gives the permutation and shear of the test's definition
    /// (pbrt-v4's, one component at a time), bit for bit: on random directions, on directions
    /// with equal, zero, negative-zero, infinite and NaN components.
    #[test]
    fn prepared_ray_is_the_scalar_set_up() {
        let reference = |o: Vec3A, d: Vec3A| {
            let a = d.abs();
            let kz = if a.x > a.y {
                if a.x > a.z { 0 } else { 2 }
            } else if a.y > a.z {
                1
            } else {
                2
            };
            let (kx, ky) = ((kz + 1) % 3, (kz + 2) % 3);
            let p = [d[kx], d[ky], d[kz]];
            let s = [-p[0] / p[2], -p[1] / p[2], 1.0 / p[2]].map(f32::to_bits);
            (kx, ky, kz, [o[kx], o[ky], o[kz]].map(f32::to_bits), s)
        };
        let special = [
            0.0,
            -0.0,
            1.0,
            -1.0,
            0.5,
            2.0,
            f32::INFINITY,
            f32::NAN,
            1e-30,
        ];
        let mut dirs: Vec<Vec3A> = Vec::new();
        for &x in &special {
            for &y in &special {
                for &z in &special {
                    dirs.push(vec3a(x, y, z));
                }
            }
        }
        let mut u = crate::bvh::lcg(1);
        let mut next = || 2.0 * u() - 1.0;
        for _ in 0..100_000 {
            dirs.push(vec3a(next(), next(), next()));
        }
        let o = vec3a(0.1, -2.0, 3.5);
        for d in dirs {
            let r = PreparedRay::new(o, d);
            let got = (
                r.kx,
                r.ky,
                r.kz,
                r.origin_permuted.map(f32::to_bits),
                [r.sx, r.sy, r.sz].map(f32::to_bits),
            );
            assert_eq!(got, reference(o, d), "direction {d}");
        }
    }

    #[test]
    fn next_float_steps_one_ulp() {
        assert!(next_float_up(1.0) > 1.0);
        assert_eq!(next_float_down(next_float_up(1.0)), 1.0);
        assert!(next_float_up(0.0) > 0.0);
        assert!(next_float_down(0.0) < 0.0);
        assert!(next_float_up(-1.0) > -1.0);
    }

    #[test]
    fn hits_the_interior_with_correct_barycentrics() {
        let tri = Triangle::new(
            vec3a(0.0, 0.0, 0.0),
            vec3a(1.0, 0.0, 0.0),
            vec3a(0.0, 1.0, 0.0),
        );
        let ray = PreparedRay::new(vec3a(0.25, 0.25, 1.0), vec3a(0.0, 0.0, -1.0));
        let hit = tri.intersect(&ray, f32::INFINITY).expect("hit");
        assert!((hit.t - 1.0).abs() < 1e-6);
        let (p, _) = tri.point_with_error(hit.b, 7);
        assert!((p - vec3a(0.25, 0.25, 0.0)).length() < 1e-6);
        assert!(tri.intersect(&ray, 0.5).is_none(), "t_max is respected");
        let miss = PreparedRay::new(vec3a(0.75, 0.75, 1.0), vec3a(0.0, 0.0, -1.0));
        assert!(tri.intersect(&miss, f32::INFINITY).is_none());
        let behind = PreparedRay::new(vec3a(0.25, 0.25, 1.0), vec3a(0.0, 0.0, 1.0));
        assert!(tri.intersect(&behind, f32::INFINITY).is_none());
    }

    #[test]
    fn shared_edge_is_watertight() {
        // Two triangles sharing the diagonal of a square; rays aimed exactly at the diagonal.
        let a = vec3a(0.1, 0.3, 0.0);
        let b = vec3a(1.7, 0.1, 0.0);
        let c = vec3a(1.9, 1.3, 0.0);
        let d = vec3a(0.3, 1.1, 0.0);
        let t1 = Triangle::new(a, b, c);
        let t2 = Triangle::new(a, c, d);
        for i in 0..=1000 {
            let s = i as f32 / 1000.0;
            let target = a + (c - a) * s;
            let origin = vec3a(0.37, -0.21, 3.3);
            let ray = PreparedRay::new(origin, target - origin);
            let hit = t1.intersect(&ray, f32::INFINITY).is_some()
                || t2.intersect(&ray, f32::INFINITY).is_some();
            assert!(hit, "ray through the shared edge at s = {s} leaked");
        }
    }

    #[test]
    fn offset_origin_never_rehits_its_surface() {
        // A large, far-away triangle: the hit point's rounding error is big in absolute terms.
        let base = vec3a(1.0e6, -2.0e6, 3.0e6);
        let tri = Triangle::new(
            base + vec3a(0.0, 0.0, 0.0),
            base + vec3a(1000.0, 3.0, 1.0),
            base + vec3a(2.0, 1000.0, -5.0),
        );
        let n = tri.normal().unwrap();
        for i in 0..200 {
            let u = ((i as f32 * 0.618).fract(), (i as f32 * 0.414).fract());
            let (p, err) = tri.sample_uniform(u);
            // Leave towards a grazing direction on the normal's side.
            let w = (vec3a(1.0, 0.3, 0.2) - n * n.dot(vec3a(1.0, 0.3, 0.2))).normalize() + n * 1e-3;
            let o = offset_ray_origin(p, err, n, w);
            let ray = PreparedRay::new(o, w);
            assert!(
                tri.intersect(&ray, f32::INFINITY).is_none(),
                "self-hit at sample {i}"
            );
        }
    }

    #[test]
    fn uniform_triangle_samples_have_uniform_barycentric_mean() {
        let tri = Triangle::new(
            vec3a(0.0, 0.0, 0.0),
            vec3a(3.0, 0.0, 0.0),
            vec3a(0.0, 3.0, 0.0),
        );
        let n = 64;
        let mut mean = Vec3A::ZERO;
        for i in 0..n {
            for j in 0..n {
                let u = ((i as f32 + 0.5) / n as f32, (j as f32 + 0.5) / n as f32);
                mean += tri.sample_uniform(u).0;
            }
        }
        mean /= (n * n) as f32;
        assert!(
            (mean - tri.centroid()).length() < 1e-2,
            "mean {mean} centroid {}",
            tri.centroid()
        );
        assert!((tri.area() - 4.5).abs() < 1e-6);
    }
}
