//! The acceleration structure: a BVH over the scene's triangles built by our binned SAH
//! ([`sah`]), collapsed to 8 wide with obvhs's cost model ([`collapse`]), and traversed as a
//! tree of float 8-wide nodes ([`node8`]) with our own watertight triangle test, run on a
//! leaf's triangles at once ([`leaf`]).
//!
//! The traversal's box test is conservative (pbrt-v4's), and hits are decided by the
//! triangle test alone, whose `t` is conservatively positive: geometry however close to a
//! ray's origin is found, at any scale. The closest hit is the minimum of (distance, triangle
//! index) over the triangles the one-triangle test finds on the ray's range, so triangles hit
//! at the same distance (a ray through an edge they share) resolve to the lower index,
//! whatever order a kernel visits them in and however the tree was built: a test compares
//! both kernels on the trees of every preset with the brute force, on 1.2 million rays that
//! graze edges and corners.

use std::time::Duration;

use glam::Vec3A;
use obvhs::{
    BvhBuildParams,
    aabb::Aabb,
    bvh2::{Bvh2, node::Bvh2Node, reinsertion::ReinsertionOptimizer},
    cwbvh::{CwBvh, builder::build_cwbvh_from_tris},
    ploc::{PlocBuilder, PlocSearchDistance},
};

use crate::geometry::{PreparedRay, Triangle};
use leaf::TriangleBlock;
use node8::{BoxRay, Node8};

mod collapse;
mod leaf;
mod node8;
mod sah;

/// How the BVH is built (the benchmark compares them).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum BvhPreset {
    /// Ours: the binned SAH ([`sah`]) on all cores, then [`collapse`]d to 8 wide.
    #[default]
    Sah,
    /// obvhs's PLOC and reinsertion (its fast preset: our build until 2026-12), then
    /// [`collapse`]d to 8 wide.
    Ploc,
    /// obvhs's slow preset: triangles split spatially before its PLOC.
    Splits,
}

impl BvhPreset {
    fn params(self) -> BvhBuildParams {
        match self {
            BvhPreset::Sah | BvhPreset::Ploc => BvhBuildParams::fast_build(),
            BvhPreset::Splits => BvhBuildParams::slow_build(),
        }
    }
}

/// The closest intersection found by [`Bvh::closest`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Index of the triangle in the slice the BVH was built from.
    pub prim: u32,
    /// Distance along the (unit) ray direction.
    pub t: f32,
    /// Barycentric weights of the triangle's three vertices.
    pub b: [f32; 3],
}

pub struct Bvh {
    /// The float 8-wide tree ([`node8`]); empty for a scene with no triangle.
    nodes: Vec<Node8>,
    /// Its depth in nodes (the traversal's stack is sized by it).
    depth: u32,
    /// The leaves' triangles, a block a leaf ([`leaf`]), in the order the nodes hold them.
    blocks: Vec<TriangleBlock>,
    /// BVH order → index in the caller's slice.
    order: Vec<u32>,
    /// The CPU has AVX2 (and popcnt, lzcnt, BMI): nodes are tested with [`node8::test_avx2`].
    avx2: bool,
}

impl Bvh {
    pub fn build(triangles: &[Triangle], preset: BvhPreset) -> Bvh {
        let positions: Vec<Vec3A> = triangles.iter().flat_map(|t| t.p).collect();
        let indices: Vec<[u32; 3]> = (0..triangles.len() as u32)
            .map(|t| [3 * t, 3 * t + 1, 3 * t + 2])
            .collect();
        Bvh::from_mesh(&positions, &indices, preset)
    }

    /// The BVH of an indexed mesh: triangle `t` has the vertices `positions[triangles[t][k]]`,
    /// and a hit's `prim` is its `t`. Built with no copy of the triangles beside the BVH: the
    /// build gets their boxes, which go as soon as its binary tree is built, before that tree
    /// is collapsed into the 8-wide one; the triangles the traversal tests are gathered into
    /// their leaves' blocks once the collapse's temporary structures are gone, and the float
    /// nodes' boxes are computed from them.
    pub fn from_mesh(positions: &[Vec3A], triangles: &[[u32; 3]], preset: BvhPreset) -> Bvh {
        let vertices = |t: &[u32; 3]| t.map(|i| positions[i as usize]);
        let Some(mut cwbvh) = (!triangles.is_empty())
            .then(|| build_cwbvh(triangles.len(), |t| vertices(&triangles[t]), preset))
        else {
            return Bvh {
                nodes: Vec::new(),
                depth: 0,
                blocks: Vec::new(),
                order: Vec::new(),
                avx2: false,
            };
        };
        // Traversal hands out leaf slots, never `primitive_indices`: it is our `order`.
        let order = std::mem::take(&mut cwbvh.primitive_indices);
        // The leaves' blocks are the only copy of the triangles the traversal tests.
        let (nodes, blocks, depth) = node8::from_cwbvh(&cwbvh, |first, count| {
            let tri = |lane: u32| vertices(&triangles[order[(first + lane) as usize] as usize]);
            let mut tris = [tri(0); 3];
            for lane in 1..count {
                tris[lane as usize] = tri(lane);
            }
            TriangleBlock::new(&tris[..count as usize], first)
        });
        drop(cwbvh);
        Bvh {
            nodes,
            depth,
            blocks,
            order,
            avx2: node8::has_avx2(),
        }
    }

    /// Closest hit with `0 < t < t_max` along the unit direction `dir`.
    #[inline]
    pub fn closest(&self, origin: Vec3A, dir: Vec3A, t_max: f32) -> Option<Hit> {
        self.closest_where(origin, dir, t_max, |_, _| true)
    }

    /// Closest hit with `0 < t < t_max` whose triangle and barycentrics `accept` takes (a
    /// cut-out's transparent texel is not a hit).
    #[inline]
    pub fn closest_where(
        &self,
        origin: Vec3A,
        dir: Vec3A,
        t_max: f32,
        accept: impl Fn(u32, [f32; 3]) -> bool,
    ) -> Option<Hit> {
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: `avx2` is set only where the CPU has AVX2 and the bit instructions.
            return unsafe { self.closest_avx2(origin, dir, t_max, accept) };
        }
        self.closest_with::<false>(origin, dir, t_max, accept)
    }

    /// [`closest_with`](Self::closest_with) compiled for AVX2, with the AVX2 node test.
    ///
    /// # Safety
    /// The CPU must have AVX2 and the bit instructions ([`node8::has_avx2`]).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,popcnt,lzcnt,bmi1,bmi2")]
    unsafe fn closest_avx2(
        &self,
        origin: Vec3A,
        dir: Vec3A,
        t_max: f32,
        accept: impl Fn(u32, [f32; 3]) -> bool,
    ) -> Option<Hit> {
        self.closest_with::<true>(origin, dir, t_max, accept)
    }

    /// The closest-hit traversal ([`node8::closest`]) with the AVX2 node test where `AVX2`,
    /// and our watertight triangle test.
    #[inline(always)]
    fn closest_with<const AVX2: bool>(
        &self,
        origin: Vec3A,
        dir: Vec3A,
        t_max: f32,
        accept: impl Fn(u32, [f32; 3]) -> bool,
    ) -> Option<Hit> {
        let ray = PreparedRay::new(origin, dir);
        let box_ray = BoxRay::new(origin, dir);
        // The best hit so far: its distance, its slot in leaf order (none yet: `usize::MAX`)
        // and its barycentrics.
        let (mut best_t, mut best_i, mut best_b) = (f32::INFINITY, usize::MAX, [0.0; 3]);
        let (mut fixed, mut heap) = (node8::fixed_stack(), Vec::new());
        let stack = node8::stack_for(self.depth, &mut fixed, &mut heap);
        node8::closest::<AVX2>(&self.nodes, stack, t_max, &box_ray, |b, count, t_best| {
            let block = &self.blocks[b];
            // Lanes beyond `t_best` lose to the best hit whatever the test says of them. The
            // range is enlarged by `1 + 2γ₃`, as a box's exit is: a lane's `t` is its scaled
            // distance times the rounded inverse of its determinant, and its range check
            // compares that scaled distance with the rounded `range · det`, so no lane at
            // `t_best` or nearer is dropped; on those lanes the test with this range is the
            // test with `t_max` (the checks are monotonic in the range).
            let t_range = (t_best * node8::exit_scale()).min(t_max);
            let hits = block.intersect(&ray, t_range, count);
            let mut found = false;
            for k in hits.lanes() {
                let (t, barycentrics) = hits.hit(k);
                let i = block.first() as usize + k;
                // The minimum of (t, triangle in the caller's numbering): the same hit
                // whatever order the tree is walked in, or however it was built. (No hit
                // yet: `best_t` is infinite, and a hit's `t` is finite.)
                if t > best_t || (t == best_t && self.order[i] >= self.order[best_i]) {
                    continue;
                }
                if !accept(self.order[i], barycentrics) {
                    continue;
                }
                (best_t, best_i, best_b) = (t, i, barycentrics);
                found = true;
            }
            found.then_some(best_t)
        });
        (best_i != usize::MAX).then(|| Hit {
            prim: self.order[best_i],
            t: best_t,
            b: best_b,
        })
    }

    /// Whether anything lies on the segment `0 < t < t_max` along the unit direction `dir`
    /// (the shadow-ray query: stops at the first hit found).
    #[inline]
    pub fn occluded(&self, origin: Vec3A, dir: Vec3A, t_max: f32) -> bool {
        self.occluded_where(origin, dir, t_max, |_, _| true)
    }

    /// [`occluded`](Self::occluded) counting only hits that `accept` takes.
    #[inline]
    pub fn occluded_where(
        &self,
        origin: Vec3A,
        dir: Vec3A,
        t_max: f32,
        accept: impl Fn(u32, [f32; 3]) -> bool,
    ) -> bool {
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: `avx2` is set only where the CPU has AVX2 and the bit instructions.
            return unsafe { self.occluded_avx2(origin, dir, t_max, accept) };
        }
        self.occluded_with::<false>(origin, dir, t_max, accept)
    }

    /// [`occluded_with`](Self::occluded_with) compiled for AVX2, with the AVX2 node test.
    ///
    /// # Safety
    /// The CPU must have AVX2 and the bit instructions ([`node8::has_avx2`]).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,popcnt,lzcnt,bmi1,bmi2")]
    unsafe fn occluded_avx2(
        &self,
        origin: Vec3A,
        dir: Vec3A,
        t_max: f32,
        accept: impl Fn(u32, [f32; 3]) -> bool,
    ) -> bool {
        self.occluded_with::<true>(origin, dir, t_max, accept)
    }

    /// The any-hit traversal ([`node8::any`]) with the AVX2 node test where `AVX2`, and our
    /// watertight triangle test.
    #[inline(always)]
    fn occluded_with<const AVX2: bool>(
        &self,
        origin: Vec3A,
        dir: Vec3A,
        t_max: f32,
        accept: impl Fn(u32, [f32; 3]) -> bool,
    ) -> bool {
        let ray = PreparedRay::new(origin, dir);
        let box_ray = BoxRay::new(origin, dir);
        let (mut fixed, mut heap) = (node8::fixed_stack(), Vec::new());
        let stack = node8::stack_for(self.depth, &mut fixed, &mut heap);
        node8::any::<AVX2>(&self.nodes, stack, t_max, &box_ray, |b, count| {
            let block = &self.blocks[b];
            let hits = block.intersect(&ray, t_max, count);
            hits.lanes()
                .any(|k| accept(self.order[block.first() as usize + k], hits.hit(k).1))
        })
    }
}

/// The CWBVH over `count` triangles, `vertices(t)` giving triangle `t`'s corners. Our binned
/// SAH by default; obvhs's PLOC and reinsertion, or its `build_cwbvh_from_tris` for the preset
/// that splits triangles (that needs the triangles themselves), for comparison.
fn build_cwbvh(
    count: usize,
    vertices: impl Fn(usize) -> [Vec3A; 3] + Sync,
    preset: BvhPreset,
) -> CwBvh {
    let params = preset.params();
    let max_leaf = params.max_prims_per_leaf.clamp(1, 3);
    let aabb = |t| Aabb::from_points(&vertices(t));
    match preset {
        BvhPreset::Sah => collapse::bvh2_to_cwbvh(&sah::build(count, aabb, max_leaf), max_leaf),
        BvhPreset::Ploc => {
            let mut bvh2 = ploc(count, aabb, &params);
            ReinsertionOptimizer::default().run(&mut bvh2, params.reinsertion_batch_ratio, None);
            collapse::bvh2_to_cwbvh(&bvh2, max_leaf)
        }
        BvhPreset::Splits => {
            let tris: Vec<obvhs::triangle::Triangle> = (0..count)
                .map(|t| {
                    let [v0, v1, v2] = vertices(t);
                    obvhs::triangle::Triangle { v0, v1, v2 }
                })
                .collect();
            build_cwbvh_from_tris(&tris, params, &mut Duration::default())
        }
    }
}

/// obvhs's `PlocBuilder::build` over the boxes `aabb(0..count)`, which it would read from a
/// slice: the same leaves and scene box, made here straight into its leaf array.
fn ploc(count: usize, aabb: impl Fn(usize) -> Aabb, params: &BvhBuildParams) -> Bvh2 {
    let mut builder = PlocBuilder::with_capacity(count);
    let mut bvh2 = Bvh2::zeroed(count);
    bvh2.reset_for_reuse(count, Some((0..count as u32).collect()));
    let mut total = Aabb::empty();
    for (t, leaf) in builder.current_nodes.iter_mut().enumerate() {
        let b = aabb(t);
        total.extend(b.min);
        total.extend(b.max);
        *leaf = Bvh2Node::new(b, 1, t as u32);
    }
    let (precision, depth) = (params.sort_precision, params.search_depth_threshold);
    match params.ploc_search_distance {
        PlocSearchDistance::Minimum => {
            builder.build_ploc_from_leaves::<1, false>(&mut bvh2, total, precision, depth)
        }
        PlocSearchDistance::VeryLow => {
            builder.build_ploc_from_leaves::<2, false>(&mut bvh2, total, precision, depth)
        }
        PlocSearchDistance::Low => {
            builder.build_ploc_from_leaves::<6, false>(&mut bvh2, total, precision, depth)
        }
        PlocSearchDistance::Medium => {
            builder.build_ploc_from_leaves::<14, false>(&mut bvh2, total, precision, depth)
        }
        PlocSearchDistance::High => {
            builder.build_ploc_from_leaves::<24, false>(&mut bvh2, total, precision, depth)
        }
        PlocSearchDistance::VeryHigh => {
            builder.build_ploc_from_leaves::<32, false>(&mut bvh2, total, precision, depth)
        }
    }
    bvh2
}

/// Brute force over every triangle: the reference the BVH is tested against (a test oracle:
/// behind the `testing` feature). The closest hit is the minimum of (t, triangle index) over
/// every triangle the one-triangle test finds on `(0, t_max)`.
#[cfg(any(test, feature = "testing"))]
pub fn closest_brute_force(
    tris: &[Triangle],
    origin: Vec3A,
    dir: Vec3A,
    t_max: f32,
) -> Option<Hit> {
    let ray = PreparedRay::new(origin, dir);
    let mut best: Option<Hit> = None;
    for (i, tri) in tris.iter().enumerate() {
        if let Some(h) = tri.intersect(&ray, t_max)
            && best.is_none_or(|b| h.t < b.t)
        {
            best = Some(Hit {
                prim: i as u32,
                t: h.t,
                b: h.b,
            });
        }
    }
    best
}

/// The tests' random numbers in [0, 1): a 64-bit LCG (Knuth's MMIX constants), its top 24
/// bits of each state.
#[cfg(test)]
fn lcg_step(state: &mut u64) -> f32 {
    *state = state
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*state >> 40) as f32) / (1u64 << 24) as f32
}

/// [`lcg_step`]'s stream from `seed`.
#[cfg(test)]
pub(crate) fn lcg(mut seed: u64) -> impl FnMut() -> f32 {
    move || lcg_step(&mut seed)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::vec3a;

    /// A small deterministic generator for test geometry (not the renderer's sample streams).
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f32 {
            lcg_step(&mut self.0)
        }
        fn v(&mut self) -> Vec3A {
            vec3a(self.next(), self.next(), self.next())
        }
    }

    fn random_soup(rng: &mut Lcg, n: usize, scale: f32, offset: Vec3A) -> Vec<Triangle> {
        (0..n)
            .map(|_| {
                let c = rng.v() * 10.0;
                let a = c + (rng.v() - 0.5) * 2.0;
                let b = c + (rng.v() - 0.5) * 2.0;
                let d = c + (rng.v() - 0.5) * 2.0;
                Triangle::new(a * scale + offset, b * scale + offset, d * scale + offset)
            })
            .collect()
    }

    fn check_against_brute_force(scale: f32, offset: Vec3A) {
        check_n_against_brute_force(500, scale, offset);
    }

    fn check_n_against_brute_force(n: usize, scale: f32, offset: Vec3A) {
        let mut rng = Lcg(7);
        let tris = random_soup(&mut rng, n, scale, offset);
        let bvh = Bvh::build(&tris, BvhPreset::Sah);
        let mut hits = 0;
        for _ in 0..3000 {
            let o = (rng.v() * 14.0 - 2.0) * scale + offset;
            let d = (rng.v() - 0.5).normalize();
            let t_max = if rng.next() < 0.5 {
                f32::INFINITY
            } else {
                rng.next() * 8.0 * scale
            };
            let a = bvh.closest(o, d, t_max);
            let b = closest_brute_force(&tris, o, d, t_max);
            assert_eq!(
                a, b,
                "bvh against brute force at scale {scale}, offset {offset}"
            );
            hits += a.is_some() as u32;
            assert_eq!(
                bvh.occluded(o, d, t_max),
                b.is_some(),
                "any-hit differs at scale {scale}"
            );
        }
        assert!(hits > 300, "the test rays must hit something ({hits})");
    }

    /// Geometry where rays graze: a height field of integer corners (each edge shared by two
    /// triangles, so a ray through an edge or a vertex hits several at the same distance),
    /// flat axis-aligned quads (walls and floors, in the plane of the axis-parallel rays),
    /// triangles whose corners coincide or line up, and a random soup.
    fn grazing_scene(rng: &mut Lcg) -> Vec<Triangle> {
        let mut tris = Vec::new();
        let height = |x: i32, z: i32| ((x * 7 + z * 13) % 5) as f32 * 0.5;
        for x in -6..6 {
            for z in -6..6 {
                let c = |dx: i32, dz: i32| {
                    vec3a((x + dx) as f32, height(x + dx, z + dz), (z + dz) as f32)
                };
                tris.push(Triangle::new(c(0, 0), c(1, 0), c(1, 1)));
                tris.push(Triangle::new(c(0, 0), c(1, 1), c(0, 1)));
            }
        }
        for k in 0..40 {
            let (a, b) = ((k % 7) as f32 - 3.0, (k % 5) as f32 - 2.0);
            let (lo, hi) = (vec3a(a, b, a), vec3a(a + 2.0, b + 1.0, a + 1.0));
            let corners = match k % 3 {
                0 => [
                    vec3a(lo.x, b, lo.z),
                    vec3a(hi.x, b, lo.z),
                    vec3a(hi.x, b, hi.z),
                ],
                1 => [
                    vec3a(a, lo.y, lo.z),
                    vec3a(a, hi.y, lo.z),
                    vec3a(a, hi.y, hi.z),
                ],
                _ => [
                    vec3a(lo.x, lo.y, a),
                    vec3a(hi.x, lo.y, a),
                    vec3a(hi.x, hi.y, a),
                ],
            };
            tris.push(Triangle::new(corners[0], corners[1], corners[2]));
            tris.push(Triangle::new(corners[0], corners[2], corners[1]));
        }
        for _ in 0..30 {
            let (a, b) = (rng.v() * 8.0 - 4.0, rng.v() * 8.0 - 4.0);
            tris.push(Triangle::new(a, a, b));
            tris.push(Triangle::new(a, (a + b) * 0.5, b));
        }
        tris.extend(random_soup(rng, 300, 0.8, Vec3A::splat(-4.0)));
        tris
    }

    /// A ray that grazes `tris`: from anywhere, or from a corner, towards a corner, a point
    /// of an edge, a point inside a triangle or anywhere, sometimes along an axis (in the plane
    /// of the flat quads); unbounded, or ending just before, at or after its target.
    fn grazing_ray(rng: &mut Lcg, tris: &[Triangle], r: u32) -> (Vec3A, Vec3A, f32) {
        let pick = |rng: &mut Lcg| &tris[(rng.next() * tris.len() as f32) as usize % tris.len()];
        let tri = pick(rng);
        let (c, k) = (r % 5, (rng.next() * 3.0) as usize % 3);
        let target = match c {
            0 => tri.p[k],
            1 => tri.p[k] + (tri.p[(k + 1) % 3] - tri.p[k]) * rng.next(),
            2 => (tri.p[k] + tri.p[(k + 1) % 3]) * 0.5,
            3 => (tri.p[0] + tri.p[1] + tri.p[2]) * (1.0 / 3.0),
            _ => rng.v() * 12.0 - 6.0,
        };
        let origin = if r.is_multiple_of(7) {
            pick(rng).p[k]
        } else if r % 4 == 1 {
            // Along an axis through the target.
            let mut o = target;
            o[(r / 4 % 3) as usize] += if r % 8 < 4 { 9.0 } else { -9.0 };
            o
        } else {
            rng.v() * 16.0 - 8.0
        };
        let dir = (target - origin).normalize_or(Vec3A::Y);
        let distance = (target - origin).length();
        let t_max = match r % 6 {
            0 => distance,
            1 => distance * 0.999_99,
            2 => distance * 1.000_01,
            _ => f32::INFINITY,
        };
        (origin, dir, t_max)
    }

    /// Every kernel on every tree, against the brute force, on rays that graze (edges and
    /// corners shared by several triangles, rays in a triangle's plane, from a corner, ending
    /// on a surface): the AVX2 traversal and the portable one, on trees built by each preset,
    /// find the same closest hit, bit for bit (the minimum of distance and triangle index, so
    /// that ties resolve alike), and the same answer to the shadow query. 1.2 million rays,
    /// each against every tree and kernel.
    #[test]
    fn every_kernel_finds_the_brute_force_hit_on_grazing_rays() {
        use rayon::prelude::*;
        let tris = grazing_scene(&mut Lcg(11));
        let mut trees = Vec::new();
        for preset in [BvhPreset::Sah, BvhPreset::Ploc, BvhPreset::Splits] {
            let fast = Bvh::build(&tris, preset);
            let mut portable = Bvh::build(&tris, preset);
            portable.avx2 = false;
            trees.push((preset, fast));
            trees.push((preset, portable));
        }
        let chunks = 120u64;
        let (hits, ties) = (0..chunks)
            .into_par_iter()
            .map(|chunk| {
                let mut rng = Lcg(0x6a2e_0000 + chunk);
                let (mut hits, mut ties) = (0u32, 0u32);
                for r in 0..10_000u32 {
                    let (o, d, t_max) = grazing_ray(&mut rng, &tris, r);
                    let expected = closest_brute_force(&tris, o, d, t_max);
                    for (preset, bvh) in &trees {
                        let avx2 = bvh.avx2;
                        assert_eq!(
                            bvh.closest(o, d, t_max),
                            expected,
                            "{preset:?} avx2 {avx2}: ray {o} {d} {t_max}"
                        );
                        assert_eq!(
                            bvh.occluded(o, d, t_max),
                            expected.is_some(),
                            "{preset:?} avx2 {avx2}: ray {o} {d} {t_max}"
                        );
                    }
                    if let Some(hit) = expected {
                        hits += 1;
                        let ray = PreparedRay::new(o, d);
                        let at_same_t = tris
                            .iter()
                            .filter(|t| t.intersect(&ray, t_max).is_some_and(|h| h.t == hit.t))
                            .count();
                        ties += (at_same_t > 1) as u32;
                    }
                }
                (hits, ties)
            })
            .reduce(|| (0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
        // The cases the test is for happened: many hits, and many ties among them.
        assert!(hits > 800_000, "{hits} hits");
        assert!(ties > 100_000, "{ties} ties");
    }

    /// Enough triangles that the SAH build splits the top on one thread and builds many
    /// subtrees on all cores, then joins them.
    #[test]
    fn agrees_with_brute_force_over_many_subtrees() {
        check_n_against_brute_force(30_000, 1.0, Vec3A::ZERO);
    }

    #[test]
    fn agrees_with_brute_force_at_unit_scale() {
        check_against_brute_force(1.0, Vec3A::ZERO);
    }

    #[test]
    fn agrees_with_brute_force_at_small_scale() {
        check_against_brute_force(1e-3, Vec3A::ZERO);
    }

    #[test]
    fn agrees_with_brute_force_at_large_scale_and_far_away() {
        check_against_brute_force(1e6, Vec3A::ZERO);
        check_against_brute_force(1.0, vec3a(1e6, -1e6, 1e6));
    }

    #[test]
    fn finds_geometry_very_close_to_the_origin() {
        // obvhs alone would skip nodes closer than 1e-4 (in direction units) to the origin.
        let s = 1e-3;
        let tri = Triangle::new(vec3a(0.0, 0.0, 0.0), vec3a(s, 0.0, 0.0), vec3a(0.0, s, 0.0));
        let bvh = Bvh::build(&[tri], BvhPreset::Sah);
        let o = vec3a(0.2 * s, 0.2 * s, 1e-7);
        let hit = bvh
            .closest(o, vec3a(0.0, 0.0, -1.0), f32::INFINITY)
            .expect("hit");
        assert!((hit.t - 1e-7).abs() < 1e-9);
        assert!(bvh.occluded(o, vec3a(0.0, 0.0, -1.0), 1.0));
    }

    #[test]
    fn empty_scene_hits_nothing() {
        let bvh = Bvh::build(&[], BvhPreset::Sah);
        assert!(bvh.closest(Vec3A::ZERO, Vec3A::X, f32::INFINITY).is_none());
        assert!(!bvh.occluded(Vec3A::ZERO, Vec3A::X, f32::INFINITY));
    }

    /// With obvhs's PLOC, the CWBVH built from the mesh is the one obvhs builds from the same
    /// triangles, node for node (PLOC from leaves we fill, and our collapse, change no node).
    #[test]
    fn the_mesh_build_is_obvhs_build_node_for_node() {
        let mut rng = Lcg(5);
        let mut tris = random_soup(&mut rng, 2500, 1.0, Vec3A::ZERO);
        // Walls and floors: flat boxes.
        for i in 0..1500 {
            let (x, z) = ((i % 50) as f32, (i / 50) as f32);
            tris.push(Triangle::new(
                vec3a(x, 0.0, z),
                vec3a(x + 1.0, 0.0, z),
                vec3a(x, 0.0, z + 1.0),
            ));
        }
        let obvhs_tris: Vec<obvhs::triangle::Triangle> = tris
            .iter()
            .map(|t| obvhs::triangle::Triangle {
                v0: t.p[0],
                v1: t.p[1],
                v2: t.p[2],
            })
            .collect();
        let preset = BvhPreset::Ploc;
        let theirs = build_cwbvh_from_tris(&obvhs_tris, preset.params(), &mut Duration::default());
        let ours = build_cwbvh(tris.len(), |t| tris[t].p, preset);
        assert!(ours.nodes.len() > 100, "{}", ours.nodes.len());
        assert!(ours.nodes == theirs.nodes, "the nodes differ");
        assert_eq!(ours.primitive_indices, theirs.primitive_indices);
    }
}
