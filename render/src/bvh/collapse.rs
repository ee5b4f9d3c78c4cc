//! Collapsing obvhs's binary BVH into its compressed 8-wide BVH (CWBVH): obvhs's
//! `cwbvh::bvh2_to_cwbvh` (the cost model of Ylitie et al. 2017, children ordered greedily by
//! ray octant), step for step with the same floating-point operations, so the tree is the same
//! node for node — but with less memory. obvhs keeps 7 cost-table entries of 8 bytes for every
//! node of the binary tree (112 bytes a triangle), more than the binary tree itself, and this
//! table is the peak of the whole load. A leaf's entries are all "leaf, at its SAH cost", so
//! here they are computed when read and only internal nodes have a row (60 bytes a triangle
//! with the row index).
//!
//! Adapted from obvhs 0.4.0, `src/cwbvh/bvh2_to_cwbvh.rs` (MIT OR Apache-2.0,
//! <https://github.com/DGriffin91/obvhs>), itself based on jan-van-bergen's GPU-Raytracer.

use glam::{UVec3, Vec3A, vec3a};
use obvhs::{
    bvh2::Bvh2,
    cwbvh::{BRANCHING, CwBvh, node::CwBvhNode},
};
use rayon::prelude::*;

const INVALID: u8 = u8::MAX;
const INVALID32: u32 = u32::MAX;
const INVALID_USIZE: usize = INVALID32 as usize;
/// obvhs's SAH cost of a primitive relative to a node.
const PRIM_COST: f32 = 0.3;
/// obvhs's `cwbvh::DENOM`: one step of the 8-bit child plane quantization.
const DENOM: f32 = 1.0 / 255.0;
const DIRECTIONS: usize = 8;
/// Cost-table row of a leaf (it has none).
const NO_ROW: u32 = u32::MAX;

#[derive(Copy, Clone, PartialEq, Default)]
enum DecisionKind {
    Leaf,
    Internal,
    #[default]
    Distribute,
}

#[derive(Copy, Clone, Default)]
struct Decision {
    cost: f32,
    kind: DecisionKind,
    distribute_left: u8,
    distribute_right: u8,
}

/// obvhs's `bvh2_to_cwbvh(bvh2, max_prims_per_leaf, true, false)`.
pub fn bvh2_to_cwbvh(bvh2: &Bvh2, max_prims_per_leaf: u32) -> CwBvh {
    if bvh2.nodes.is_empty() {
        return CwBvh::default();
    }
    let mut rows = vec![NO_ROW; bvh2.nodes.len()];
    let mut internal = 0u32;
    for (row, node) in rows.iter_mut().zip(&bvh2.nodes) {
        if !node.is_leaf() {
            *row = internal;
            internal += 1;
        }
    }
    let mut c = Collapser {
        bvh2,
        rows,
        decisions: vec![Decision::default(); internal as usize * 7],
        direction_lut: std::array::from_fn(|s| {
            vec3a(
                if (s & 0b100) != 0 { -1.0 } else { 1.0 },
                if (s & 0b010) != 0 { -1.0 } else { 1.0 },
                if (s & 0b001) != 0 { -1.0 } else { 1.0 },
            )
        }),
    };
    c.calculate_cost(0, max_prims_per_leaf);
    let mut out = Out::new();
    c.convert(&mut out, 0, 0, 0);
    CwBvh {
        nodes: out.nodes,
        primitive_indices: out.primitive_indices,
        total_aabb: *bvh2.nodes[0].aabb(),
        exact_node_aabbs: None,
        uses_spatial_splits: bvh2.uses_spatial_splits,
    }
}

/// Below this depth of the 8-wide tree, a node's internal children are converted on all
/// cores, each into an [`Out`] of its own, appended in order: the nodes obvhs's depth-first
/// conversion lays out, in the same order.
const PARALLEL_DEPTH: usize = 2;

/// The 8-wide nodes and leaf order made so far, in depth-first order: a node's children are
/// made together, then the subtree of each internal child in turn.
struct Out {
    nodes: Vec<CwBvhNode>,
    primitive_indices: Vec<u32>,
}

impl Out {
    /// Room for the root only.
    fn new() -> Out {
        Out {
            nodes: vec![CwBvhNode::default()],
            primitive_indices: Vec::new(),
        }
    }

    /// Append `part`, a subtree converted on its own (its root at 0), whose root is our node
    /// `slot`: its node `i ≥ 1` becomes our next, and its indices follow ours.
    fn append(&mut self, slot: usize, part: Out) {
        let node_offset = self.nodes.len() as u32 - 1;
        let primitive_offset = self.primitive_indices.len() as u32;
        let moved = |mut n: CwBvhNode| {
            n.child_base_idx += node_offset;
            n.primitive_base_idx += primitive_offset;
            n
        };
        self.nodes[slot] = moved(part.nodes[0]);
        self.nodes.extend(part.nodes[1..].iter().map(|&n| moved(n)));
        self.primitive_indices
            .extend_from_slice(&part.primitive_indices);
    }
}

struct Collapser<'a> {
    bvh2: &'a Bvh2,
    /// Each binary node's row in `decisions` ([`NO_ROW`] for a leaf).
    rows: Vec<u32>,
    /// 7 entries per internal binary node: the best way to spend `i + 1` child slots on it.
    decisions: Vec<Decision>,
    direction_lut: [Vec3A; DIRECTIONS],
}

impl Collapser<'_> {
    /// Binary node `node`'s 7 entries; a leaf's, which obvhs stores, are computed: all "leaf",
    /// at its SAH cost.
    #[inline]
    fn row(&self, node: usize) -> [Decision; 7] {
        match self.rows[node] {
            NO_ROW => {
                let n = &self.bvh2.nodes[node];
                [Decision {
                    cost: n.aabb().half_area() * (n.prim_count as f32) * PRIM_COST,
                    kind: DecisionKind::Leaf,
                    ..Decision::default()
                }; 7]
            }
            row => {
                let at = row as usize * 7;
                std::array::from_fn(|i| self.decisions[at + i])
            }
        }
    }

    /// The kind of entry `i` of binary node `node`'s row.
    #[inline]
    fn kind(&self, node: usize, i: usize) -> DecisionKind {
        match self.rows[node] {
            NO_ROW => DecisionKind::Leaf,
            row => self.decisions[row as usize * 7 + i].kind,
        }
    }

    /// Make 8-wide node `node_index_bvh8` (already in `out`) of binary node `node_index_bvh2`,
    /// its children, and their subtrees, at `depth` of the 8-wide tree.
    fn convert(&self, out: &mut Out, node_index_bvh8: usize, node_index_bvh2: usize, depth: usize) {
        let mut node = out.nodes[node_index_bvh8];
        let aabb = self.bvh2.nodes[node_index_bvh2].aabb();
        let node_p = aabb.min;
        node.p = node_p.into();

        let e = ((aabb.max - aabb.min).max(Vec3A::splat(1e-20)) * DENOM)
            .log2()
            .ceil()
            .exp2();
        let rcp_e = 1.0 / e;
        let e: UVec3 = UVec3::new(e.x.to_bits(), e.y.to_bits(), e.z.to_bits()) >> 23u32;
        node.e = [e.x as u8, e.y as u8, e.z as u8];

        let mut children = [INVALID32; 8];
        let mut child_count = 0;
        self.get_children(node_index_bvh2, &mut children, &mut child_count, 0);
        self.order_children(node_index_bvh2, &mut children, child_count as usize);

        node.imask = 0;
        node.primitive_base_idx = out.primitive_indices.len() as u32;
        node.child_base_idx = out.nodes.len() as u32;

        let mut num_internal_nodes = 0;
        let mut num_primitives = 0_u32;
        for (i, &child_index) in children.iter().enumerate() {
            if child_index == INVALID32 {
                continue;
            }
            let child_aabb = self.bvh2.nodes[child_index as usize].aabb();
            let child_min = ((child_aabb.min - node_p) * rcp_e)
                .floor()
                .clamp(Vec3A::ZERO, Vec3A::splat(255.0));
            let child_max = ((child_aabb.max - node_p) * rcp_e)
                .ceil()
                .clamp(Vec3A::ZERO, Vec3A::splat(255.0));
            node.child_min_x[i] = child_min.x as u8;
            node.child_min_y[i] = child_min.y as u8;
            node.child_min_z[i] = child_min.z as u8;
            node.child_max_x[i] = child_max.x as u8;
            node.child_max_y[i] = child_max.y as u8;
            node.child_max_z[i] = child_max.z as u8;

            match self.kind(child_index as usize, 0) {
                DecisionKind::Leaf => {
                    let primitive_count = self.count_primitives(out, child_index as usize);
                    // The three highest bits: the primitive count in unary.
                    node.child_meta[i] = num_primitives as u8
                        | match primitive_count {
                            1 => 0b0010_0000,
                            2 => 0b0110_0000,
                            3 => 0b1110_0000,
                            _ => unreachable!("a CWBVH leaf holds 1 to 3 primitives"),
                        };
                    num_primitives += primitive_count;
                }
                DecisionKind::Internal => {
                    node.imask |= 1u8 << i;
                    node.child_meta[i] = (24 + i as u8) | 0b0010_0000;
                    num_internal_nodes += 1;
                }
                DecisionKind::Distribute => unreachable!("slot 0 never distributes"),
            }
        }
        out.nodes
            .resize(out.nodes.len() + num_internal_nodes, CwBvhNode::default());
        out.nodes[node_index_bvh8] = node;

        // The internal children: (their 8-wide slot, their binary node).
        let internal = children
            .iter()
            .enumerate()
            .filter(|&(i, &c)| c != INVALID32 && (node.imask & (1 << i)) != 0)
            .enumerate()
            .map(|(offset, (_, &c))| (node.child_base_idx as usize + offset, c as usize));
        if depth < PARALLEL_DEPTH && num_internal_nodes > 1 {
            let internal: Vec<(usize, usize)> = internal.collect();
            let parts: Vec<Out> = internal
                .par_iter()
                .map(|&(_, child)| {
                    let mut part = Out::new();
                    self.convert(&mut part, 0, child, depth + 1);
                    part
                })
                .collect();
            for (&(slot, _), part) in internal.iter().zip(parts) {
                out.append(slot, part);
            }
        } else {
            for (slot, child) in internal {
                self.convert(out, slot, child, depth + 1);
            }
        }
    }

    /// The primitives under binary node `node_index`, appended to the leaf order.
    fn count_primitives(&self, out: &mut Out, node_index: usize) -> u32 {
        let node = self.bvh2.nodes[node_index];
        if node.is_leaf() {
            let first = node.first_index as usize;
            out.primitive_indices.extend_from_slice(
                &self.bvh2.primitive_indices[first..first + node.prim_count as usize],
            );
            return node.prim_count;
        }
        self.count_primitives(out, node.first_index as usize)
            + self.count_primitives(out, (node.first_index + 1) as usize)
    }

    /// Fill the cost table below `node_index`; returns its primitive count.
    fn calculate_cost(&mut self, node_index: usize, max_prims_per_leaf: u32) -> u32 {
        let node = &self.bvh2.nodes[node_index];
        if node.is_leaf() {
            return node.prim_count;
        }
        let half_area = node.aabb().half_area();
        let first_index = node.first_index as usize;
        let num_primitives = self.calculate_cost(first_index, max_prims_per_leaf)
            + self.calculate_cost(first_index + 1, max_prims_per_leaf);
        let row = self.rows[node_index] as usize * 7;
        let (left, right) = (self.row(first_index), self.row(first_index + 1));

        // i = 0 (i = 1 in the paper): a leaf, or an internal node distributing 7 slots.
        {
            let cost_leaf = if num_primitives <= max_prims_per_leaf {
                (num_primitives as f32) * half_area * PRIM_COST
            } else {
                f32::INFINITY
            };
            let mut cost_distribute = f32::INFINITY;
            let mut distribute_left = INVALID;
            let mut distribute_right = INVALID;
            for k in 0..7 {
                let c = left[k].cost + right[6 - k].cost;
                if c < cost_distribute {
                    cost_distribute = c;
                    distribute_left = k as u8;
                    distribute_right = 6 - k as u8;
                }
            }
            let cost_internal = cost_distribute + half_area;
            let decision = &mut self.decisions[row];
            if cost_leaf < cost_internal {
                decision.kind = DecisionKind::Leaf;
                decision.cost = cost_leaf;
            } else {
                decision.kind = DecisionKind::Internal;
                decision.cost = cost_internal;
            }
            decision.distribute_left = distribute_left;
            decision.distribute_right = distribute_right;
        }
        // i = 1..7 (2..8 in the paper): distribute i + 1 slots between the two children.
        for i in 1..7 {
            let node_i = row + i;
            let mut cost_distribute = self.decisions[node_i - 1].cost;
            let mut distribute_left = INVALID;
            let mut distribute_right = INVALID;
            for k in 0..i {
                let c = left[k].cost + right[i - k - 1].cost;
                if c < cost_distribute {
                    cost_distribute = c;
                    distribute_left = k as u8;
                    distribute_right = i as u8 - k as u8 - 1;
                }
            }
            let decision = &mut self.decisions[node_i];
            decision.cost = cost_distribute;
            if distribute_left != INVALID {
                decision.kind = DecisionKind::Distribute;
                decision.distribute_left = distribute_left;
                decision.distribute_right = distribute_right;
            } else {
                self.decisions[node_i] = self.decisions[node_i - 1];
            }
        }
        num_primitives
    }

    /// The binary nodes that become the children of the 8-wide node made of `node_index`
    /// spending `i + 1` slots.
    fn get_children(
        &self,
        node_index: usize,
        children: &mut [u32; 8],
        child_count: &mut u32,
        i: usize,
    ) {
        let node = &self.bvh2.nodes[node_index];
        if node.is_leaf() {
            children[*child_count as usize] = node_index as u32;
            *child_count += 1;
            return;
        }
        let decision = self.decisions[self.rows[node_index] as usize * 7 + i];
        for (child, slots) in [
            (node.first_index, decision.distribute_left),
            (node.first_index + 1, decision.distribute_right),
        ] {
            if self.kind(child as usize, slots as usize) == DecisionKind::Distribute {
                self.get_children(child as usize, children, child_count, slots as usize);
            } else {
                children[*child_count as usize] = child;
                *child_count += 1;
            }
        }
    }

    /// Arrange the children so that the order the traversal visits them in follows from the
    /// ray's octant (greedy assignment of children to octant slots by centroid offset).
    fn order_children(&self, node_index: usize, children: &mut [u32; 8], child_count: usize) {
        let p = self.bvh2.nodes[node_index].aabb().center();
        let mut cost = [[f32::MAX; DIRECTIONS]; BRANCHING];
        for (s, d) in self.direction_lut.iter().enumerate() {
            for c in 0..child_count {
                let v = self.bvh2.nodes[children[c] as usize].aabb().center() - p;
                cost[c][s] = d.dot(v);
            }
        }
        let mut assignment = [INVALID_USIZE; BRANCHING];
        let mut slot_filled = [false; DIRECTIONS];
        loop {
            let mut min_cost = f32::MAX;
            let mut min_slot = INVALID_USIZE;
            let mut min_index = INVALID_USIZE;
            for c in 0..child_count {
                if assignment[c] == INVALID_USIZE {
                    for (s, &filled) in slot_filled.iter().enumerate() {
                        if !filled && cost[c][s] < min_cost {
                            min_cost = cost[c][s];
                            min_slot = s;
                            min_index = c;
                        }
                    }
                }
            }
            if min_slot == INVALID_USIZE {
                break;
            }
            slot_filled[min_slot] = true;
            assignment[min_index] = min_slot;
        }
        let original_order = std::mem::replace(children, [INVALID32; 8]);
        for c in 0..child_count {
            children[assignment[c]] = original_order[c];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::vec3a;
    use obvhs::{
        BvhBuildParams, aabb::Aabb, bvh2::reinsertion::ReinsertionOptimizer,
        cwbvh::bvh2_to_cwbvh::bvh2_to_cwbvh as obvhs_bvh2_to_cwbvh, ploc::PlocBuilder,
    };

    /// The same CWBVH as obvhs's conversion, node for node and leaf for leaf, for scattered
    /// boxes and flat ones tiling a plane, at every leaf size.
    #[test]
    fn the_collapse_is_obvhs_node_for_node() {
        let mut next = crate::bvh::lcg(0x2545_f491_4f6c_dd1du64);
        let mut boxes = Vec::new();
        for i in 0..3000 {
            let c = if i % 2 == 0 {
                vec3a((i % 100) as f32, 0.0, (i / 100) as f32)
            } else {
                vec3a(next(), next(), next()) * 100.0
            };
            let d = vec3a(next(), next() * (i % 2) as f32, next());
            boxes.push(Aabb::new(c, c + d));
        }
        let params = BvhBuildParams::fast_build();
        let mut bvh2 = PlocBuilder::with_capacity(boxes.len()).build(
            params.ploc_search_distance,
            &boxes,
            (0..boxes.len() as u32).collect(),
            params.sort_precision,
            params.search_depth_threshold,
        );
        ReinsertionOptimizer::default().run(&mut bvh2, params.reinsertion_batch_ratio, None);
        for leaf in 1..=3 {
            let ours = bvh2_to_cwbvh(&bvh2, leaf);
            let theirs = obvhs_bvh2_to_cwbvh(&bvh2, leaf, true, false);
            assert!(ours.nodes.len() > 100, "{}", ours.nodes.len());
            assert!(
                ours.nodes == theirs.nodes,
                "leaf size {leaf}: the nodes differ"
            );
            assert_eq!(ours.primitive_indices, theirs.primitive_indices);
            assert_eq!(ours.total_aabb, theirs.total_aabb);
        }
    }
}
