//! The 8-wide tree the rays traverse: each node holds its 8 children's boxes as floats, an
//! axis's lower and upper bounds in 8 lanes each, so one node test is 6 loads, 6 subtractions,
//! 6 products and the slabs' min and max over 8 children at once. The traversal keeps a stack
//! of the children a ray enters with their entry distances: the nearest is taken first, and a
//! child entered beyond the closest hit found so far is dropped when it comes off the stack.
//!
//! The tree is the CWBVH our collapse builds (its grouping of children, its leaves and their
//! triangle order), with each child's exact box in place of the 8-bit quantized one: a child
//! leaf's box is its triangles' and an inner child's is the union of its children's, computed
//! from the triangles the traversal tests. The float node is 224 bytes where a quantized one
//! is 80, and it needs no decoding and no bit bookkeeping between nodes.
//!
//! The box test is pbrt-v4's (`Bounds3::IntersectP`): the exit distance is enlarged by
//! `1 + 2γ₃`, which covers the rounding of `(bound − origin) · (1 / direction)`, so a box the
//! ray meets is never missed. A direction's zero component has an infinite inverse; where the
//! ray lies in a slab's plane its distance is NaN and is passed over (each `min`/`max` takes
//! the slab's distance as the operand it drops when NaN), so a ray running along a face, or in
//! the plane of a flat box, enters it. Both node tests, the AVX2 one and the portable one, compute the
//! same IEEE operations in the same order on every lane (no fused multiply-add), so the
//! traversal does not depend on the machine; nor does the hit depend on the traversal (the
//! closest is the minimum of distance and triangle index: see [`Bvh`](super::Bvh)).

use std::mem::MaybeUninit;

use glam::Vec3A;
use obvhs::cwbvh::CwBvh;
use rayon::prelude::*;

use super::leaf::TriangleBlock;
use crate::geometry::gamma;

/// A child slot's reference: an inner node's index, or `LEAF | count << COUNT_SHIFT | block`
/// for the leaf of `count` triangles in block `block` ([`TriangleBlock`]). An empty slot is a
/// leaf of none.
const LEAF: u32 = 1 << 31;
const COUNT_SHIFT: u32 = 26;
const BLOCK_MASK: u32 = (1 << COUNT_SHIFT) - 1;
const EMPTY: u32 = LEAF;

/// Stack entries the traversal keeps without allocating; enough for trees of
/// [`FIXED_STACK_DEPTH`] levels (each level leaves at most 7 entries behind).
const FIXED_STACK: usize = 256;
pub const FIXED_STACK_DEPTH: u32 = (FIXED_STACK as u32 - 1) / 7;

/// One node: per axis, the 8 children's lower then upper bounds (`[x_lo, x_hi, y_lo, y_hi,
/// z_lo, z_hi]`), and the children. An empty slot's box is empty (+∞ below, −∞ above), which
/// no ray enters.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(32))]
pub struct Node8 {
    pub bounds: [[f32; 8]; 6],
    pub children: [u32; 8],
}

impl Node8 {
    const EMPTY: Node8 = Node8 {
        bounds: [
            [f32::INFINITY; 8],
            [f32::NEG_INFINITY; 8],
            [f32::INFINITY; 8],
            [f32::NEG_INFINITY; 8],
            [f32::INFINITY; 8],
            [f32::NEG_INFINITY; 8],
        ],
        children: [EMPTY; 8],
    };

    fn set(&mut self, slot: usize, lo: Vec3A, hi: Vec3A, child: u32) {
        for axis in 0..3 {
            self.bounds[2 * axis][slot] = lo[axis];
            self.bounds[2 * axis + 1][slot] = hi[axis];
        }
        self.children[slot] = child;
    }
}

/// The float tree of `cwbvh`, its leaves' blocks and its depth in nodes. `block(first,
/// count)` makes the block of the leaf of `count` triangles from `first` in leaf order. The
/// nodes are laid out level by level from the root (a node's inner children next to each
/// other in the level below), the blocks in the order of the nodes that hold them, and each
/// level's boxes are computed on all cores from the level below it, the deepest first. What a
/// node holds does not depend on the thread count.
pub fn from_cwbvh(
    cwbvh: &CwBvh,
    block: impl Fn(u32, u32) -> TriangleBlock + Sync,
) -> (Vec<Node8>, Vec<TriangleBlock>, u32) {
    let n = cwbvh.nodes.len();
    if n == 0 {
        return (Vec::new(), Vec::new(), 0);
    }
    // The CWBVH's nodes in level order, and where each level starts in it.
    let mut order: Vec<u32> = Vec::with_capacity(n);
    let mut level_starts = vec![0usize];
    order.push(0);
    while *level_starts.last().unwrap() < order.len() {
        let level = *level_starts.last().unwrap()..order.len();
        level_starts.push(order.len());
        for k in level {
            let node = &cwbvh.nodes[order[k] as usize];
            for slot in 0..8 {
                if !node.is_child_empty(slot) && !node.is_leaf(slot) {
                    order.push(node.child_node_index(slot));
                }
            }
        }
    }
    assert_eq!(
        order.len(),
        n,
        "every CWBVH node is reached once from the root"
    );
    let mut new_index = vec![0u32; n];
    for (k, &old) in order.iter().enumerate() {
        new_index[old as usize] = k as u32;
    }
    // The leaves in the order of their nodes, each node's first block, and the blocks,
    // gathered on all cores (a collect keeps the order).
    let mut first_block = Vec::with_capacity(n);
    let mut leaves: Vec<(u32, u32)> = Vec::new();
    for &old in &order {
        first_block.push(leaves.len() as u32);
        let node = &cwbvh.nodes[old as usize];
        for slot in 0..8 {
            if !node.is_child_empty(slot) && node.is_leaf(slot) {
                leaves.push(node.child_primitives(slot));
            }
        }
    }
    assert!(
        leaves.len() <= BLOCK_MASK as usize + 1,
        "{} leaves",
        leaves.len()
    );
    let blocks: Vec<TriangleBlock> = leaves
        .par_iter()
        .map(|&(first, count)| block(first, count))
        .collect();
    drop(leaves);
    // Every node and box is written once, by the pass over its level, on all cores (and the
    // pages are first touched there too).
    let mut nodes: Vec<Node8> = Vec::with_capacity(n);
    let mut boxes: Vec<(Vec3A, Vec3A)> = Vec::with_capacity(n);
    let depth = level_starts.len() - 1;
    {
        let (nodes_out, boxes_out) = (nodes.spare_capacity_mut(), boxes.spare_capacity_mut());
        for level in (0..depth).rev() {
            let (start, end) = (level_starts[level], level_starts[level + 1]);
            let (this_boxes, below) = boxes_out[start..n].split_at_mut(end - start);
            // SAFETY: the levels below this one were written by the passes before it.
            let below = unsafe {
                &*(below as *const [MaybeUninit<(Vec3A, Vec3A)>] as *const [(Vec3A, Vec3A)])
            };
            nodes_out[start..end]
                .par_iter_mut()
                .zip(this_boxes)
                .zip(&order[start..end])
                .zip(start..end)
                .for_each(|(((out, union), &old), k)| {
                    let first = first_block[k];
                    let (node, b) = node8_of(&cwbvh.nodes[old as usize], &blocks, first, |c| {
                        let c = new_index[c as usize];
                        (c, below[c as usize - end])
                    });
                    out.write(node);
                    union.write(b);
                });
        }
    }
    // SAFETY: the levels partition 0..n (every node was reached once) and each level's pass
    // wrote all of its nodes and boxes.
    unsafe {
        nodes.set_len(n);
    }
    (nodes, blocks, depth as u32)
}

/// The float node of CWBVH node `node` and the union of its children's boxes: leaf
/// children's boxes from their triangles, in `blocks` from `first_block` on in slot order,
/// inner children's index and box from `inner(index in the CWBVH)`.
fn node8_of(
    node: &obvhs::cwbvh::node::CwBvhNode,
    blocks: &[TriangleBlock],
    first_block: u32,
    inner: impl Fn(u32) -> (u32, (Vec3A, Vec3A)),
) -> (Node8, (Vec3A, Vec3A)) {
    let mut out = Node8::EMPTY;
    let (mut lo_all, mut hi_all) = (Vec3A::INFINITY, Vec3A::NEG_INFINITY);
    let mut block = first_block;
    for slot in 0..8 {
        if node.is_child_empty(slot) {
            continue;
        }
        let (lo, hi, child) = if node.is_leaf(slot) {
            let (_, count) = node.child_primitives(slot);
            assert!(count <= 3, "a leaf of {count}");
            let (lo, hi) = blocks[block as usize].bounds();
            let child = LEAF | count << COUNT_SHIFT | block;
            block += 1;
            (lo, hi, child)
        } else {
            let (c, (lo, hi)) = inner(node.child_node_index(slot));
            (lo, hi, c)
        };
        out.set(slot, lo, hi, child);
        lo_all = lo_all.min(lo);
        hi_all = hi_all.max(hi);
    }
    (out, (lo_all, hi_all))
}

/// A ray's constants for the node test: origin, inverse direction and, per axis, which of the
/// two bounds it enters first (the lower where the direction is positive).
#[derive(Clone, Copy, Debug)]
pub struct BoxRay {
    origin: [f32; 3],
    inv_dir: [f32; 3],
    near: [usize; 3],
    far: [usize; 3],
}

/// `1 + 2γ₃`: the exit distance's enlargement (pbrt-v4). The closest-hit query enlarges the
/// range it tests a leaf with by the same factor (`Bvh::closest_with`).
pub(super) fn exit_scale() -> f32 {
    1.0 + 2.0 * gamma(3)
}

impl BoxRay {
    /// `dir`'s inverse is exact: a zero component gives an infinite one, and a slab the ray
    /// runs along gives a NaN distance where the ray lies in its plane, which the test
    /// ignores (the ray is inside that slab, as it is everywhere between its planes).
    pub fn new(origin: Vec3A, dir: Vec3A) -> BoxRay {
        let inv = dir.recip();
        // By the inverse's sign, so a −0 component enters at the upper bound.
        let near = [
            (inv.x < 0.0) as usize,
            2 + (inv.y < 0.0) as usize,
            4 + (inv.z < 0.0) as usize,
        ];
        BoxRay {
            origin: origin.to_array(),
            inv_dir: inv.to_array(),
            near,
            far: [near[0] ^ 1, near[1] ^ 1, near[2] ^ 1],
        }
    }

    /// `slab(axis, bound)` for the bound each axis enters at, then for the one it leaves at:
    /// the slab distances both node tests compute (one child at a time or 8 at once).
    #[inline(always)]
    fn slabs<T>(&self, slab: impl Fn(usize, usize) -> T) -> ([T; 3], [T; 3]) {
        (
            std::array::from_fn(|a| slab(a, self.near[a])),
            std::array::from_fn(|a| slab(a, self.far[a])),
        )
    }
}

/// `a > b ? a : b` and `a < b ? a : b`: what `maxps`/`minps` compute lane by lane (NaN and
/// equal zeros included), so the portable test is the AVX2 one. Where `a` is NaN, `b`.
#[inline(always)]
fn max_ps(a: f32, b: f32) -> f32 {
    if a > b { a } else { b }
}
#[inline(always)]
fn min_ps(a: f32, b: f32) -> f32 {
    if a < b { a } else { b }
}

/// The children of `node` that the ray enters at a distance no more than `t_limit` (and
/// leaves at one no less than 0), as a bit mask, and each child's entry distance.
#[inline(always)]
pub fn test_portable(node: &Node8, ray: &BoxRay, t_limit: f32) -> (u32, [f32; 8]) {
    let scale = exit_scale();
    let mut mask = 0;
    let mut t_near = [0.0f32; 8];
    for (i, t_near) in t_near.iter_mut().enumerate() {
        let ([nx, ny, nz], [fx, fy, fz]) =
            ray.slabs(|a, which| (node.bounds[which][i] - ray.origin[a]) * ray.inv_dir[a]);
        // Each slab's distance is the first operand, so a NaN one is passed over.
        let t0 = max_ps(nx, max_ps(ny, max_ps(nz, 0.0)));
        let t1 = min_ps(
            min_ps(fx, min_ps(fy, min_ps(fz, f32::INFINITY))) * scale,
            t_limit,
        );
        mask |= ((t0 <= t1) as u32) << i;
        *t_near = t0;
    }
    (mask, t_near)
}

/// [`test_portable`] with AVX2, lane for lane the same operations.
///
/// # Safety
/// The CPU must have AVX2 and the bit instructions ([`has_avx2`]).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,popcnt,lzcnt,bmi1,bmi2")]
#[inline]
pub unsafe fn test_avx2(node: &Node8, ray: &BoxRay, t_limit: f32) -> (u32, [f32; 8]) {
    use std::arch::x86_64::*;
    // SAFETY: `which` is one of a `BoxRay`'s `near` and `far`, all below 6, and the load
    // reads the 8 aligned floats of that bound array.
    let load = |which: usize| unsafe { _mm256_load_ps(node.bounds.get_unchecked(which).as_ptr()) };
    let ([nx, ny, nz], [fx, fy, fz]) = ray.slabs(|a, which| {
        _mm256_mul_ps(
            _mm256_sub_ps(load(which), _mm256_set1_ps(ray.origin[a])),
            _mm256_set1_ps(ray.inv_dir[a]),
        )
    });
    let t0 = _mm256_max_ps(
        nx,
        _mm256_max_ps(ny, _mm256_max_ps(nz, _mm256_setzero_ps())),
    );
    let exit = _mm256_min_ps(
        fx,
        _mm256_min_ps(fy, _mm256_min_ps(fz, _mm256_set1_ps(f32::INFINITY))),
    );
    let t1 = _mm256_min_ps(
        _mm256_mul_ps(exit, _mm256_set1_ps(exit_scale())),
        _mm256_set1_ps(t_limit),
    );
    let mask = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(t0, t1)) as u32;
    let mut t_near = [0.0f32; 8];
    // SAFETY: 8 floats into an array of 8.
    unsafe { _mm256_storeu_ps(t_near.as_mut_ptr(), t0) };
    (mask, t_near)
}

/// Whether this CPU can run [`test_avx2`] and the traversals compiled with it: AVX2, and the
/// bit instructions every AVX2 CPU has (the traversal counts bits and finds the lowest one at
/// every step; without `popcnt` a count takes a dozen instructions).
pub fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
            && std::arch::is_x86_feature_detected!("popcnt")
            && std::arch::is_x86_feature_detected!("lzcnt")
            && std::arch::is_x86_feature_detected!("bmi1")
            && std::arch::is_x86_feature_detected!("bmi2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// The AVX2 node test where `AVX2` (only ever set inside functions compiled for AVX2, which
/// it is inlined into), else the portable one.
#[inline(always)]
fn test<const AVX2: bool>(node: &Node8, ray: &BoxRay, t_limit: f32) -> (u32, [f32; 8]) {
    #[cfg(target_arch = "x86_64")]
    if AVX2 {
        // SAFETY: `AVX2` is set only where the CPU has AVX2 and the bit instructions.
        return unsafe { test_avx2(node, ray, t_limit) };
    }
    test_portable(node, ray, t_limit)
}

/// The block and the triangle count of a leaf reference.
#[inline(always)]
fn leaf_block(child: u32) -> (usize, usize) {
    (
        (child & BLOCK_MASK) as usize,
        ((child & !LEAF) >> COUNT_SHIFT) as usize,
    )
}

/// Where the ray enters one child of `node` only (`mask`) and it is a node, that node: both
/// traversals go straight into it. (A lone leaf goes through the stack, so that leaves are
/// tested in one place, which inlines.)
#[inline(always)]
fn lone_inner_child(node: &Node8, mask: u32) -> Option<u32> {
    if mask == 0 || mask & (mask - 1) != 0 {
        return None;
    }
    let child = node.children[mask.trailing_zeros() as usize];
    (child & LEAF == 0).then_some(child)
}

/// A traversal stack for a tree of `depth` levels: `fixed` (on the thread's stack) up to
/// [`FIXED_STACK_DEPTH`] levels, `heap` beyond.
#[inline(always)]
pub fn stack_for<'a>(
    depth: u32,
    fixed: &'a mut [MaybeUninit<u64>; FIXED_STACK],
    heap: &'a mut Vec<MaybeUninit<u64>>,
) -> &'a mut [MaybeUninit<u64>] {
    if depth <= FIXED_STACK_DEPTH {
        fixed
    } else {
        heap.resize(7 * depth as usize + 1, MaybeUninit::uninit());
        heap
    }
}

/// Storage for [`stack_for`]'s fixed stack.
#[inline(always)]
pub fn fixed_stack() -> [MaybeUninit<u64>; FIXED_STACK] {
    [MaybeUninit::uninit(); FIXED_STACK]
}

/// Closest-hit traversal from the root: `leaf(block, count, t_best)` tests the `count`
/// triangles of leaf block `block` against the range `(0, t_best)` and returns the new
/// closest distance if one is a (closer) hit. Children
/// are visited nearest entry first; one entered beyond `t_best` (enlarged like an exit) is
/// skipped. Returns nothing: `leaf` keeps the hit.
#[inline(always)]
pub fn closest<const AVX2: bool>(
    nodes: &[Node8],
    stack: &mut [MaybeUninit<u64>],
    t_max: f32,
    ray: &BoxRay,
    mut leaf: impl FnMut(usize, usize, f32) -> Option<f32>,
) {
    if nodes.is_empty() {
        return;
    }
    let scale = exit_scale();
    let mut t_best = t_max;
    let mut sp = 0usize;
    let mut node = &nodes[0];
    loop {
        let (mut mask, t_near) = test::<AVX2>(node, ray, t_best * scale);
        if let Some(child) = lone_inner_child(node, mask) {
            node = &nodes[child as usize];
            continue;
        }
        // Onto the stack in decreasing entry distance, the nearest on top. An entry is its
        // distance's bits above its child's, and distances are never negative or NaN (they
        // start at +0), so entries compare as their distances do, ties by child.
        let base = sp;
        while mask != 0 {
            let slot = mask.trailing_zeros() as usize;
            mask &= mask - 1;
            let e = (t_near[slot].to_bits() as u64) << 32 | node.children[slot] as u64;
            let mut j = sp;
            while j > base {
                // SAFETY: entries below `sp` are written.
                let below = unsafe { stack[j - 1].assume_init() };
                if below >= e {
                    break;
                }
                stack[j] = MaybeUninit::new(below);
                j -= 1;
            }
            stack[j] = MaybeUninit::new(e);
            sp += 1;
        }
        loop {
            if sp == 0 {
                return;
            }
            sp -= 1;
            // SAFETY: entries below `sp` are written.
            let e = unsafe { stack[sp].assume_init() };
            if f32::from_bits((e >> 32) as u32) > t_best * scale {
                continue;
            }
            let child = e as u32;
            if child & LEAF == 0 {
                node = &nodes[child as usize];
                break;
            }
            let (block, count) = leaf_block(child);
            if let Some(t) = leaf(block, count, t_best) {
                t_best = t;
            }
        }
    }
}

/// Any-hit traversal from the root over the range `(0, t_max)`: true as soon as
/// `leaf(block, count)` (the `count` triangles of leaf block `block`) is.
#[inline(always)]
pub fn any<const AVX2: bool>(
    nodes: &[Node8],
    stack: &mut [MaybeUninit<u64>],
    t_max: f32,
    ray: &BoxRay,
    mut leaf: impl FnMut(usize, usize) -> bool,
) -> bool {
    if nodes.is_empty() {
        return false;
    }
    let t_limit = t_max * exit_scale();
    let mut sp = 0usize;
    let mut node = &nodes[0];
    loop {
        let (mut mask, _) = test::<AVX2>(node, ray, t_limit);
        if let Some(child) = lone_inner_child(node, mask) {
            node = &nodes[child as usize];
            continue;
        }
        while mask != 0 {
            let slot = mask.trailing_zeros() as usize;
            mask &= mask - 1;
            stack[sp] = MaybeUninit::new(node.children[slot] as u64);
            sp += 1;
        }
        loop {
            if sp == 0 {
                return false;
            }
            sp -= 1;
            // SAFETY: entries below `sp` are written.
            let child = unsafe { stack[sp].assume_init() } as u32;
            if child & LEAF == 0 {
                node = &nodes[child as usize];
                break;
            }
            let (block, count) = leaf_block(child);
            if leaf(block, count) {
                return true;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::vec3a;

    /// Random nodes — boxes of any size, flat ones (walls and floors), empty slots — against
    /// rays from everywhere, axis-parallel, with zero components and short: the AVX2 test
    /// gives the portable test's mask and entry distances, bit for bit.
    #[test]
    fn the_avx2_test_is_the_portable_test_bit_for_bit() {
        if !has_avx2() {
            eprintln!("no AVX2 on this CPU: nothing to compare");
            return;
        }
        let mut next = crate::bvh::lcg(0x005e_ed0f_b0c5);
        let mut nodes = Vec::new();
        for n in 0..300 {
            let mut node = Node8::EMPTY;
            for slot in 0..8 {
                if (n + slot) % 7 == 3 {
                    continue;
                }
                let lo = vec3a(next(), next(), next()) * 20.0 - 10.0;
                let mut size = vec3a(next(), next(), next()) * 4.0;
                if slot % 3 == 0 {
                    size[slot % 3] = 0.0;
                }
                node.set(slot, lo, lo + size, slot as u32);
            }
            nodes.push(node);
        }
        let (mut hits, mut compared) = (0, 0);
        for r in 0..2000 {
            let origin = vec3a(next(), next(), next()) * 30.0 - 15.0;
            let mut dir = vec3a(next(), next(), next()) - 0.5;
            match r % 5 {
                0 => dir = vec3a(dir.x, 0.0, 0.0),
                1 => dir.y = 0.0,
                _ => {}
            }
            let mut dir = dir.normalize_or(Vec3A::X);
            let mut origin = origin;
            if r % 4 == 3 {
                // In the plane of one of the bounds, along it: a NaN slab distance.
                let (node, slot, axis) = (r % nodes.len(), r % 8, r % 3);
                origin[axis] = nodes[node].bounds[2 * axis + r % 2][slot];
                dir[axis] = if r % 8 < 4 { 0.0 } else { -0.0 };
            }
            let ray = BoxRay::new(origin, dir);
            let t_limit = if r % 3 == 0 { 2.0 } else { f32::INFINITY };
            for node in &nodes {
                let (mask, t) = test_portable(node, &ray, t_limit);
                // SAFETY: the CPU has AVX2 (checked above).
                let (mask2, t2) = unsafe { test_avx2(node, &ray, t_limit) };
                assert_eq!(mask, mask2, "{node:?} {ray:?}");
                assert_eq!(
                    t.map(f32::to_bits),
                    t2.map(f32::to_bits),
                    "{node:?} {ray:?}"
                );
                hits += mask.count_ones();
                compared += 1;
            }
        }
        assert!(compared == 600_000 && hits > 5_000, "{compared} {hits}");
    }

    /// A ray running along a face of a box, or in the plane of a flat box, enters it (in
    /// either direction, whichever sign its zero components have); one that leaves the plane
    /// does not.
    #[test]
    fn a_ray_along_a_face_enters_the_box() {
        let mut node = Node8::EMPTY;
        node.set(0, vec3a(0.0, 0.0, 0.0), vec3a(1.0, 1.0, 0.0), LEAF);
        node.set(1, vec3a(0.0, 0.0, -1.0), vec3a(1.0, 1.0, 0.0), LEAF);
        node.set(2, vec3a(0.0, 0.0, 0.0), vec3a(1.0, 1.0, 1.0), LEAF);
        let both = |ray: &BoxRay| {
            let portable = test_portable(&node, ray, f32::INFINITY).0;
            if has_avx2() {
                // SAFETY: the CPU has AVX2 (checked).
                assert_eq!(portable, unsafe { test_avx2(&node, ray, f32::INFINITY).0 });
            }
            portable
        };
        for (origin, dir) in [
            (vec3a(-1.0, 0.5, 0.0), vec3a(1.0, 0.0, 0.0)),
            (vec3a(-1.0, 0.5, 0.0), vec3a(1.0, -0.0, -0.0)),
            (vec3a(2.0, 0.5, 0.0), vec3a(-1.0, 0.0, 0.0)),
            (
                vec3a(0.5, 0.0, 0.0),
                vec3a(0.0, 0.0, 0.0) - vec3a(0.0, -1.0, 0.0),
            ),
        ] {
            assert_eq!(both(&BoxRay::new(origin, dir)), 0b111, "{origin} {dir}");
        }
        let leaving = vec3a(1.0, 0.0, 1e-3).normalize();
        assert_eq!(both(&BoxRay::new(vec3a(-1.0, 0.5, 0.0), leaving)), 0b100);
    }

    /// A chain of nodes deeper than the fixed stack, each with its next node and 7 leaves
    /// the ray enters: every leaf is reached once, by both traversals, on the heap stack.
    #[test]
    fn a_tree_deeper_than_the_fixed_stack_is_traversed_on_the_heap() {
        // 7 entries a level: more than the fixed stack holds.
        let depth = 60;
        assert!(7 * depth as usize > FIXED_STACK);
        let nodes: Vec<Node8> = (0..depth)
            .map(|k| {
                let mut node = Node8::EMPTY;
                let (lo, hi) = (Vec3A::splat(-1.0), Vec3A::splat(1.0));
                if k + 1 < depth {
                    node.set(0, lo, hi, k + 1);
                }
                for slot in 1..8 {
                    node.set(
                        slot,
                        lo,
                        hi,
                        LEAF | 1 << COUNT_SHIFT | (k * 8 + slot as u32),
                    );
                }
                node
            })
            .collect();
        let ray = BoxRay::new(vec3a(0.0, 0.0, -5.0), Vec3A::Z);
        let (mut fixed, mut heap) = (fixed_stack(), Vec::new());
        let stack = stack_for(depth, &mut fixed, &mut heap);
        assert!(stack.len() > FIXED_STACK);
        let mut seen = Vec::new();
        closest::<false>(&nodes, stack, f32::INFINITY, &ray, |block, count, _| {
            assert_eq!(count, 1);
            seen.push(block);
            None
        });
        seen.sort();
        let expected: Vec<usize> = (0..depth as usize)
            .flat_map(|k| (1..8).map(move |s| k * 8 + s))
            .collect();
        assert_eq!(seen, expected);
        let mut count = 0;
        assert!(!any::<false>(&nodes, stack, f32::INFINITY, &ray, |_, n| {
            count += n;
            false
        }));
        assert_eq!(count, expected.len());
    }
}
