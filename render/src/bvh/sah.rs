//! The binary BVH that [`super::collapse`] turns into the 8-wide one, built top-down by the
//! binned surface-area heuristic (Wald 2007), in place over one array of the triangles' boxes
//! and indices.
//!
//! Each split sorts a node's triangles into [`BINS`] equal slabs of their centroids' box along
//! each axis and takes the plane between two slabs that minimises `A_left n_left + A_right
//! n_right` (the expected cost of testing the two children, by the surface-area heuristic).
//! A node of at most `max_leaf` triangles is a leaf (the 8-wide node's limit, 3).
//!
//! Memory: beside the mesh, a box and an index per triangle (32 bytes) while it builds, and
//! the binary nodes (32 bytes, about one per triangle with leaves of 1 to 3).
//!
//! Determinism: the tree depends only on the triangles, never on the thread count. The top of
//! the tree is split on all cores (`rayon::join`, and the binning of a long range in chunks:
//! its boxes' unions and counts are exact in any order), the subtrees below [`task_size`]
//! triangles each on one thread, and the parts are laid out in a fixed order.

use glam::{UVec3, Vec3A, Vec4};
use obvhs::{
    aabb::Aabb,
    bvh2::{Bvh2, node::Bvh2Node},
};
use rayon::prelude::*;

/// Slabs per axis a node's triangles are sorted into, and for nodes of fewer than
/// [`FEW`] triangles (where setting up and sweeping 32 slabs costs more than the binning).
const BINS: usize = 32;
const FEW_BINS: usize = 8;
const FEW: usize = 48;
/// Ranges at least this long are binned on all cores, in chunks of [`BIN_CHUNK`].
const PARALLEL_BINNING: usize = 1 << 15;
const BIN_CHUNK: usize = 1 << 13;

/// A triangle's box and index, in 32 bytes (two SIMD lanes' worth): the build moves these, so
/// that a node's triangles are read in order.
#[derive(Clone, Copy)]
struct PrimRef {
    /// The box's minimum, and in the fourth lane the triangle's index (its bits).
    min_index: Vec4,
    max: Vec3A,
}

impl PrimRef {
    fn new(aabb: &Aabb, index: u32) -> PrimRef {
        PrimRef {
            min_index: aabb.min.extend(f32::from_bits(index)),
            max: aabb.max,
        }
    }

    #[inline]
    fn index(&self) -> u32 {
        self.min_index.w.to_bits()
    }

    #[inline]
    fn aabb(&self) -> Aabb {
        Aabb::new(Vec3A::from_vec4(self.min_index), self.max)
    }

    /// Twice the box's centre (the split planes are placed in this doubled space).
    #[inline]
    fn centroid2(&self) -> Vec3A {
        Vec3A::from_vec4(self.min_index) + self.max
    }
}

/// A node-to-be: its triangles' box and their doubled centroids' box.
#[derive(Clone, Copy)]
struct Range {
    bounds: Aabb,
    centroids: Aabb,
}

impl Range {
    const EMPTY: Range = Range {
        bounds: EMPTY_AABB,
        centroids: EMPTY_AABB,
    };

    fn merge(&self, other: &Range) -> Range {
        Range {
            bounds: self.bounds.union(&other.bounds),
            centroids: self.centroids.union(&other.centroids),
        }
    }
}

const EMPTY_AABB: Aabb = Aabb {
    min: Vec3A::INFINITY,
    max: Vec3A::NEG_INFINITY,
};

#[derive(Clone, Copy)]
struct Bin {
    bounds: Aabb,
    count: u32,
}

impl Bin {
    const EMPTY: Bin = Bin {
        bounds: EMPTY_AABB,
        count: 0,
    };

    fn merge(&self, other: &Bin) -> Bin {
        Bin {
            bounds: self.bounds.union(&other.bounds),
            count: self.count + other.count,
        }
    }
}

/// Where a node's triangles are split: along `axis`, the slabs below `bin` go left.
#[derive(Clone, Copy)]
struct Split {
    axis: usize,
    bin: usize,
    left: Aabb,
    right: Aabb,
}

/// The slabs (of `B`) along the three axes of a doubled centroid `c`, in a range starting at
/// `lo` with `scale` slabs per unit.
#[inline]
fn bins_of<const B: usize>(c: Vec3A, lo: Vec3A, scale: Vec3A) -> UVec3 {
    ((c - lo) * scale)
        .min(Vec3A::splat((B - 1) as f32))
        .max(Vec3A::ZERO)
        .as_uvec3()
}

/// `B` slabs per the doubled centroids' extent along each axis (0 where it is flat).
fn scales<const B: usize>(centroids: &Aabb) -> Vec3A {
    let extent = centroids.max - centroids.min;
    Vec3A::from_array(std::array::from_fn(|a| {
        if extent[a] > 0.0 {
            B as f32 / extent[a]
        } else {
            0.0
        }
    }))
}

/// obvhs's binary BVH over `count` triangles with boxes `aabb(t)`: nodes whose
/// `first_index` is their first child (the second follows it) or, for a leaf of 1 to
/// `max_leaf` triangles, their first slot in `primitive_indices`. Every child comes after
/// its parent.
pub fn build(count: usize, aabb: impl Fn(usize) -> Aabb + Sync, max_leaf: u32) -> Bvh2 {
    if count == 0 {
        return Bvh2::default();
    }
    let mut refs: Vec<PrimRef> = (0..count)
        .into_par_iter()
        .map(|t| PrimRef::new(&aabb(t), t as u32))
        .collect();
    let max_leaf = max_leaf.max(1) as usize;
    let root = range_of(&refs);
    let nodes = build_tree(&mut refs, root, max_leaf);
    let primitive_indices = refs.par_iter().map(PrimRef::index).collect();
    Bvh2 {
        nodes,
        primitive_indices,
        ..Bvh2::default()
    }
}

/// The range of `refs`, on all cores for many.
fn range_of(refs: &[PrimRef]) -> Range {
    let fill = |chunk: &[PrimRef]| {
        let mut r = Range::EMPTY;
        for p in chunk {
            r.bounds = r.bounds.union(&p.aabb());
            r.centroids.extend(p.centroid2());
        }
        r
    };
    reduce_chunks(refs, fill, || Range::EMPTY, |a, b| a.merge(&b))
}

/// `fill` of `refs`: at once for a short range, else of each chunk of [`BIN_CHUNK`] on all
/// cores, the chunks' results `merge`d (which must not depend on the order: unions, counts).
fn reduce_chunks<T: Send>(
    refs: &[PrimRef],
    fill: impl Fn(&[PrimRef]) -> T + Sync + Send,
    empty: impl Fn() -> T + Sync + Send,
    merge: impl Fn(T, T) -> T + Sync + Send,
) -> T {
    if refs.len() < PARALLEL_BINNING {
        fill(refs)
    } else {
        refs.par_chunks(BIN_CHUNK).map(fill).reduce(empty, merge)
    }
}

/// Subtrees of fewer triangles than this are built each on one thread: about 64 of them
/// (a few per core, for balance), never smaller than 4096.
fn task_size(count: usize) -> usize {
    (count / 64).max(4096)
}

/// Below this depth the top of the tree is split with `rayon::join`; a range still at least
/// [`task_size`] long there (only splits that peel off a few triangles again and again get
/// there) is built on one thread, without recursion.
const TOP_DEPTH: usize = 48;

/// The top of the tree: splits, down to subtrees built each on one thread.
enum Top {
    Split(Aabb, Box<[Top; 2]>),
    /// The subtree's nodes, its root first, its children indices its own.
    Subtree(Vec<Bvh2Node>),
}

/// The whole tree: its top split on all cores, its subtrees built each on one thread, then
/// laid out in a fixed order (the top's nodes first, then each subtree's), so the same tree
/// has the same nodes whatever thread built which part.
fn build_tree(refs: &mut [PrimRef], root: Range, max_leaf: usize) -> Vec<Bvh2Node> {
    let top = build_top(refs, 0, root, task_size(refs.len()), max_leaf, 0);
    let mut nodes = vec![Bvh2Node::default()];
    let mut subtrees = Vec::new();
    let mut todo = vec![(0usize, top)];
    while let Some((slot, top)) = todo.pop() {
        match top {
            Top::Split(bounds, children) => {
                let first = nodes.len();
                nodes[slot] = Bvh2Node::new(bounds, 0, first as u32);
                nodes.push(Bvh2Node::default());
                nodes.push(Bvh2Node::default());
                let [left, right] = *children;
                todo.push((first + 1, right));
                todo.push((first, left));
            }
            Top::Subtree(subtree) => subtrees.push((slot, subtree)),
        }
    }
    let total = nodes.len() + subtrees.iter().map(|(_, s)| s.len() - 1).sum::<usize>();
    nodes.reserve_exact(total - nodes.len());
    for (slot, subtree) in subtrees {
        // The subtree's node i ≥ 1 goes to offset + i − 1, its root to its slot.
        let offset = nodes.len() as u32;
        let moved = |mut n: Bvh2Node| {
            if !n.is_leaf() {
                n.first_index = offset + n.first_index - 1;
            }
            n
        };
        nodes[slot] = moved(subtree[0]);
        nodes.extend(subtree[1..].iter().map(|&n| moved(n)));
    }
    nodes
}

/// The top of the tree over `refs` (slots `start..` of the whole array), at `depth`.
fn build_top(
    refs: &mut [PrimRef],
    start: usize,
    range: Range,
    task: usize,
    max_leaf: usize,
    depth: usize,
) -> Top {
    if refs.len() < task || depth == TOP_DEPTH {
        return Top::Subtree(build_subtree(refs, start, range, max_leaf));
    }
    let (left_len, left, right) = split(refs, &range);
    let (l, r) = refs.split_at_mut(left_len);
    let (l, r) = rayon::join(
        || build_top(l, start, left, task, max_leaf, depth + 1),
        || build_top(r, start + left_len, right, task, max_leaf, depth + 1),
    );
    Top::Split(range.bounds, Box::new([l, r]))
}

/// The subtree over `refs` (slots `start..` of the whole array), root first.
fn build_subtree(
    refs: &mut [PrimRef],
    start: usize,
    root: Range,
    max_leaf: usize,
) -> Vec<Bvh2Node> {
    // About one node a triangle with leaves of 1 to 3.
    let mut nodes = Vec::with_capacity(refs.len() + 1);
    nodes.push(Bvh2Node::default());
    let mut todo = vec![(0usize, 0usize, refs.len(), root)];
    while let Some((slot, at, len, range)) = todo.pop() {
        if len <= max_leaf {
            nodes[slot] = Bvh2Node::new(range.bounds, len as u32, (start + at) as u32);
            continue;
        }
        let (left_len, left, right) = split(&mut refs[at..at + len], &range);
        let first = nodes.len();
        nodes[slot] = Bvh2Node::new(range.bounds, 0, first as u32);
        nodes.push(Bvh2Node::default());
        nodes.push(Bvh2Node::default());
        todo.push((first + 1, at + left_len, len - left_len, right));
        todo.push((first, at, left_len, left));
    }
    nodes
}

/// Split `refs` (more than one) in place: the left part's length and the two parts' ranges.
fn split(refs: &mut [PrimRef], range: &Range) -> (usize, Range, Range) {
    if refs.len() < FEW {
        split_with::<FEW_BINS>(refs, range)
    } else {
        split_with::<BINS>(refs, range)
    }
}

fn split_with<const B: usize>(refs: &mut [PrimRef], range: &Range) -> (usize, Range, Range) {
    let scale = scales::<B>(&range.centroids);
    let lo = range.centroids.min;
    if let Some(split) = best_split::<B>(refs, lo, scale) {
        let (axis, bin) = (split.axis, split.bin);
        let goes_left = |p: &PrimRef| (bins_of::<B>(p.centroid2(), lo, scale)[axis] as usize) < bin;
        let (left_len, left_centroids, right_centroids) = partition(refs, goes_left);
        return (
            left_len,
            Range {
                bounds: split.left,
                centroids: left_centroids,
            },
            Range {
                bounds: split.right,
                centroids: right_centroids,
            },
        );
    }
    // Every centroid in one slab on every axis (they coincide): halve the range as it is.
    let half = refs.len() / 2;
    let (a, b) = refs.split_at(half);
    (half, range_of(a), range_of(b))
}

/// The `B` bins along each axis of `refs`, on all cores for many.
fn bins<const B: usize>(refs: &[PrimRef], lo: Vec3A, scale: Vec3A) -> [[Bin; B]; 3] {
    let fill = |chunk: &[PrimRef]| {
        let mut bins = [[Bin::EMPTY; B]; 3];
        for p in chunk {
            let (aabb, slabs) = (p.aabb(), bins_of::<B>(p.centroid2(), lo, scale));
            for axis in 0..3 {
                let bin = &mut bins[axis][slabs[axis] as usize];
                bin.bounds = bin.bounds.union(&aabb);
                bin.count += 1;
            }
        }
        bins
    };
    let merge = |a: [[Bin; B]; 3], b: [[Bin; B]; 3]| {
        std::array::from_fn(|axis| std::array::from_fn(|k| a[axis][k].merge(&b[axis][k])))
    };
    reduce_chunks(refs, fill, || [[Bin::EMPTY; B]; 3], merge)
}

/// The plane of least SAH cost with triangles on both sides, if there is one.
fn best_split<const B: usize>(refs: &[PrimRef], lo: Vec3A, scale: Vec3A) -> Option<Split> {
    let bins = bins::<B>(refs, lo, scale);
    let mut best: Option<(f32, Split)> = None;
    for (axis, bins) in bins.iter().enumerate() {
        if scale[axis] == 0.0 {
            // Flat: every triangle fell into the first slab.
            continue;
        }
        // right[k]: the union of slabs k.. and their count.
        let mut right = [Bin::EMPTY; B];
        let mut acc = Bin::EMPTY;
        for k in (1..B).rev() {
            acc = acc.merge(&bins[k]);
            right[k] = acc;
        }
        let mut left = Bin::EMPTY;
        for k in 1..B {
            left = left.merge(&bins[k - 1]);
            let r = &right[k];
            if left.count == 0 || r.count == 0 {
                continue;
            }
            let cost =
                left.bounds.half_area() * left.count as f32 + r.bounds.half_area() * r.count as f32;
            if best.as_ref().is_none_or(|(c, _)| cost < *c) {
                best = Some((
                    cost,
                    Split {
                        axis,
                        bin: k,
                        left: left.bounds,
                        right: r.bounds,
                    },
                ));
            }
        }
    }
    best.map(|(_, s)| s)
}

/// Partition `refs` in place, `goes_left` first: the left part's length and both parts'
/// doubled centroids' boxes. Visits each once.
fn partition(refs: &mut [PrimRef], goes_left: impl Fn(&PrimRef) -> bool) -> (usize, Aabb, Aabb) {
    let (mut left, mut right) = (Aabb::empty(), Aabb::empty());
    let (mut i, mut j) = (0, refs.len());
    loop {
        while i < j && goes_left(&refs[i]) {
            left.extend(refs[i].centroid2());
            i += 1;
        }
        while i < j && !goes_left(&refs[j - 1]) {
            right.extend(refs[j - 1].centroid2());
            j -= 1;
        }
        if i >= j {
            break;
        }
        refs.swap(i, j - 1);
        left.extend(refs[i].centroid2());
        right.extend(refs[j - 1].centroid2());
        i += 1;
        j -= 1;
    }
    (i, left, right)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::vec3a;

    /// A soup of small random triangles, a floor of flat ones and a stack of identical ones
    /// (centroids that coincide, which no plane separates).
    fn mesh(n: usize) -> Vec<[Vec3A; 3]> {
        let mut next = crate::bvh::lcg(3);
        let mut tris = Vec::with_capacity(n);
        while tris.len() < n {
            let k = tris.len();
            let tri = match k % 3 {
                0 => {
                    let c = vec3a(next(), next(), next()) * 20.0;
                    let mut e = || vec3a(next(), next(), next()) - 0.5;
                    [c, c + e(), c + e()]
                }
                1 => {
                    let (x, z) = ((k % 211) as f32, (k / 211) as f32);
                    [
                        vec3a(x, 0.0, z),
                        vec3a(x + 1.0, 0.0, z),
                        vec3a(x, 0.0, z + 1.0),
                    ]
                }
                _ if k % 7 == 2 => [
                    vec3a(5.0, 5.0, 5.0),
                    vec3a(6.0, 5.0, 5.0),
                    vec3a(5.0, 6.0, 5.0),
                ],
                _ => {
                    let c = vec3a(next(), next() * 0.01, next()) * 40.0;
                    [c, c + vec3a(0.3, 0.0, 0.0), c + vec3a(0.0, 0.0, 0.3)]
                }
            };
            tris.push(tri);
        }
        tris
    }

    fn build_mesh(tris: &[[Vec3A; 3]], max_leaf: u32) -> Bvh2 {
        build(tris.len(), |t| Aabb::from_points(&tris[t]), max_leaf)
    }

    /// Every triangle is in exactly one leaf of 1 to `max_leaf`, every node's box is exactly
    /// its children's (or its triangles') union, and every child is reached once.
    fn check_tree(tris: &[[Vec3A; 3]], bvh: &Bvh2, max_leaf: u32) {
        let mut seen = vec![false; tris.len()];
        let mut reached = vec![false; bvh.nodes.len()];
        let mut todo = vec![0usize];
        reached[0] = true;
        while let Some(n) = todo.pop() {
            let node = &bvh.nodes[n];
            let mut union = Aabb::empty();
            if node.is_leaf() {
                assert!(
                    (1..=max_leaf).contains(&node.prim_count),
                    "leaf of {}",
                    node.prim_count
                );
                let first = node.first_index as usize;
                for &t in &bvh.primitive_indices[first..first + node.prim_count as usize] {
                    assert!(!seen[t as usize], "triangle {t} in two leaves");
                    seen[t as usize] = true;
                    union = union.union(&Aabb::from_points(&tris[t as usize]));
                }
            } else {
                for c in [node.first_index as usize, node.first_index as usize + 1] {
                    assert!(!reached[c], "node {c} has two parents");
                    reached[c] = true;
                    union = union.union(bvh.nodes[c].aabb());
                    todo.push(c);
                }
            }
            assert_eq!(union, *node.aabb(), "node {n}'s box is not its content's");
        }
        assert!(seen.iter().all(|&s| s), "a triangle is in no leaf");
        assert!(reached.iter().all(|&r| r), "a node is unreachable");
    }

    #[test]
    fn the_tree_holds_every_triangle_once_in_exact_boxes() {
        for n in [1, 2, 3, 4, 7, 100, 5000, 70_000] {
            let tris = mesh(n);
            for max_leaf in [1, 3] {
                check_tree(&tris, &build_mesh(&tris, max_leaf), max_leaf);
            }
        }
    }

    /// The same nodes whatever the number of threads (the top is split on one, the binning of
    /// long ranges and the subtrees shared by all).
    #[test]
    fn the_tree_does_not_depend_on_the_thread_count() {
        let tris = mesh(120_000);
        let on = |threads| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| build_mesh(&tris, 3))
        };
        let key = |b: &Bvh2| -> Vec<(Aabb, u32, u32)> {
            b.nodes
                .iter()
                .map(|n| (*n.aabb(), n.prim_count, n.first_index))
                .collect()
        };
        let one = on(1);
        for threads in [2, 3, 8] {
            let other = on(threads);
            assert!(
                key(&one) == key(&other),
                "{threads} threads: the nodes differ"
            );
            assert_eq!(
                one.primitive_indices, other.primitive_indices,
                "{threads} threads"
            );
        }
    }

    /// The surface-area cost of the tree (nodes' areas plus triangles' leaf areas, relative
    /// to the root's) is no more than that of obvhs's PLOC with reinsertion on the same mesh.
    #[test]
    fn the_tree_costs_no_more_than_obvhs_ploc() {
        use obvhs::{BvhBuildParams, bvh2::reinsertion::ReinsertionOptimizer, ploc::PlocBuilder};
        fn cost(b: &Bvh2) -> f32 {
            let root = b.nodes[0].aabb().half_area();
            let sum: f64 = b
                .nodes
                .iter()
                .map(|n| {
                    let a = n.aabb().half_area() as f64;
                    if n.is_leaf() {
                        a * n.prim_count as f64
                    } else {
                        a
                    }
                })
                .sum();
            (sum / root as f64) as f32
        }
        let tris = mesh(20_000);
        let aabbs: Vec<Aabb> = tris.iter().map(|t| Aabb::from_points(t)).collect();
        let params = BvhBuildParams::medium_build();
        let mut ploc = PlocBuilder::new().build(
            obvhs::ploc::PlocSearchDistance::Medium,
            &aabbs,
            (0..tris.len() as u32).collect(),
            params.sort_precision,
            params.search_depth_threshold,
        );
        ReinsertionOptimizer::default().run(&mut ploc, params.reinsertion_batch_ratio, None);
        // A leaf of one triangle each, as PLOC's, for a like-for-like cost.
        let ours = build_mesh(&tris, 1);
        let (ours, theirs) = (cost(&ours), cost(&ploc));
        assert!(ours <= theirs, "SAH cost {ours} > PLOC's {theirs}");
    }
}
