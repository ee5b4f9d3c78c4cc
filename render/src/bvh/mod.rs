//! The acceleration structure: a BVH over the scene's triangles built by our binned SAH
//! ([`sah`]), collapsed to 8 wide with obvhs's cost model ([`collapse`]), and traversed as a
//! tree of float 8-wide nodes ([`node8`]) with our own watertight triangle test, run on a
//! leaf's triangles at once ([`leaf`]).
//!
//! The traversal's box test is conservative (pbrt-v4's), and hits are decided by the
//! triangle test alone, whose `t` is conservatively positive: geometry however close to a
//! ray's origin is found, at any scale.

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
        let mut best: Option<Hit> = None;
        let (mut fixed, mut heap) = (node8::fixed_stack(), Vec::new());
        let stack = node8::stack_for(self.depth, &mut fixed, &mut heap);
        node8::closest::<AVX2>(&self.nodes, stack, t_max, &box_ray, |b, count, t_leaf| {
            let block = &self.blocks[b];
            let hits = block.intersect(&ray, t_leaf, count);
            let mut found = None::<f32>;
            for k in hits.lanes() {
                // Until a lane of this leaf is hit, the range is the one the block was tested
                // with; after, a later lane is checked against the closer hit.
                if found.is_some_and(|t_best| !hits.within(k, t_best)) {
                    continue;
                }
                let (t, barycentrics) = hits.hit(k);
                let i = block.first() as usize + k;
                if !accept(self.order[i], barycentrics) {
                    continue;
                }
                best = Some(Hit {
                    prim: i as u32,
                    t,
                    b: barycentrics,
                });
                found = Some(t);
            }
            found
        });
        best.map(|h| Hit {
            prim: self.order[h.prim as usize],
            ..h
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
/// behind the `testing` feature).
#[cfg(any(test, feature = "testing"))]
pub fn closest_brute_force(
    tris: &[Triangle],
    origin: Vec3A,
    dir: Vec3A,
    t_max: f32,
) -> Option<Hit> {
    let ray = PreparedRay::new(origin, dir);
    let mut best: Option<Hit> = None;
    let mut t_best = t_max;
    for (i, tri) in tris.iter().enumerate() {
        if let Some(h) = tri.intersect(&ray, t_best) {
            t_best = h.t;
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
fn lcg(mut seed: u64) -> impl FnMut() -> f32 {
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
            match (a, b) {
                (Some(a), Some(b)) => {
                    hits += 1;
                    assert_eq!(a.t, b.t, "closest distance differs at scale {scale}");
                    if a.prim != b.prim {
                        // Only a tie (two triangles at exactly the same t) may differ.
                        let ray = PreparedRay::new(o, d);
                        let other = tris[a.prim as usize].intersect(&ray, f32::INFINITY);
                        assert_eq!(other.map(|h| h.t), Some(b.t));
                    }
                }
                (None, None) => {}
                _ => panic!("bvh {a:?} vs brute force {b:?} at scale {scale}, offset {offset}"),
            }
            assert_eq!(
                bvh.occluded(o, d, t_max),
                b.is_some(),
                "any-hit differs at scale {scale}"
            );
        }
        assert!(hits > 300, "the test rays must hit something ({hits})");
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
