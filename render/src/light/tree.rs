//! A light hierarchy (pbrt-v4's `BVHLightSampler`): a binary tree over the emitters whose nodes
//! bound position (a box), power, and the directions the emitters face (a cone of normals).
//! Sampling descends from the root, choosing each child with probability proportional to a
//! conservative *importance* at the shading point — `Φ cosθ' cosθ_i' / d²` with the angles
//! widened by the bounds — so the emitter pmf is the product of the choices made, costs
//! O(log |S|), and is positive for every emitter that can light the point (the bounds are
//! conservative), which keeps the estimator unbiased.

use glam::Vec3A;
use tessera_scene::unfused::cross;

use super::emitter::Emitter;
use super::sampler::{LightChoice, LightSampler};

/// A cone of directions: axis `w` and the cosine of its half-angle (−1: all directions).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Cone {
    w: Vec3A,
    cos_theta: f32,
}

impl Cone {
    fn entire() -> Cone {
        Cone {
            w: Vec3A::Z,
            cos_theta: -1.0,
        }
    }

    /// The smallest cone (of this construction) holding both (pbrt-v4's `Union`).
    fn union(a: Cone, b: Cone) -> Cone {
        let theta_a = libm::acosf(a.cos_theta.clamp(-1.0, 1.0));
        let theta_b = libm::acosf(b.cos_theta.clamp(-1.0, 1.0));
        let theta_d = libm::acosf(a.w.dot(b.w).clamp(-1.0, 1.0));
        if (theta_d + theta_b).min(std::f32::consts::PI) <= theta_a {
            return a;
        }
        if (theta_d + theta_a).min(std::f32::consts::PI) <= theta_b {
            return b;
        }
        let theta_o = (theta_a + theta_d + theta_b) / 2.0;
        if theta_o >= std::f32::consts::PI {
            return Cone::entire();
        }
        let theta_r = theta_o - theta_a;
        let axis = cross(a.w, b.w);
        if axis.length_squared() == 0.0 {
            return Cone::entire();
        }
        let w = rotate(a.w, axis.normalize(), theta_r);
        Cone {
            w,
            cos_theta: libm::cosf(theta_o),
        }
    }
}

/// Rodrigues' rotation of `v` by `angle` about the unit `axis`.
fn rotate(v: Vec3A, axis: Vec3A, angle: f32) -> Vec3A {
    let (s, c) = libm::sincosf(angle);
    (v * c + cross(axis, v) * s + axis * axis.dot(v) * (1.0 - c)).normalize()
}

/// Bounds of a set of one-sided Lambertian emitters.
#[derive(Clone, Copy, Debug)]
struct LightBounds {
    lo: Vec3A,
    hi: Vec3A,
    phi: f32,
    normals: Cone,
}

impl LightBounds {
    fn of(e: &Emitter) -> LightBounds {
        let p = e.shape.p;
        LightBounds {
            lo: p[0].min(p[1]).min(p[2]),
            hi: p[0].max(p[1]).max(p[2]),
            phi: e.power,
            normals: Cone {
                w: e.normal,
                cos_theta: 1.0,
            },
        }
    }

    fn union(a: &LightBounds, b: &LightBounds) -> LightBounds {
        LightBounds {
            lo: a.lo.min(b.lo),
            hi: a.hi.max(b.hi),
            phi: a.phi + b.phi,
            normals: Cone::union(a.normals, b.normals),
        }
    }

    /// A conservative importance of these emitters at `p` (unit normal `n` facing the side
    /// being shaded): zero only if none of them can light `p`.
    fn importance(&self, p: Vec3A, n: Vec3A) -> f32 {
        let centre = (self.lo + self.hi) * 0.5;
        let diagonal = self.hi - self.lo;
        let d2 = (p - centre)
            .length_squared()
            .max(diagonal.length() * 0.5 * diagonal.length() * 0.5);
        // Directions from p into the bounding sphere of the box: a cone of half-angle θ_b.
        let radius2 = diagonal.length_squared() * 0.25;
        let to_p = p - centre;
        let dist2 = to_p.length_squared();
        let (cos_b, sin_b) = if dist2 <= radius2 {
            (-1.0, 0.0)
        } else {
            let sin2 = radius2 / dist2;
            ((1.0 - sin2).max(0.0).sqrt(), sin2.sqrt())
        };
        if cos_b <= -1.0 {
            // p inside the bounds: no angle can be bounded.
            return self.phi / d2;
        }
        let wi = to_p / dist2.sqrt(); // from the emitters towards p
        // Emitter side: the angle between the normals' cone and wi, less the cone's and the
        // bounds' spread; one-sided Lambertian emitters give nothing past 90°.
        let cos_w = self.normals.w.dot(wi);
        let sin_w = (1.0 - cos_w * cos_w).max(0.0).sqrt();
        let (cos_o, sin_o) = (
            self.normals.cos_theta,
            (1.0 - self.normals.cos_theta.powi(2)).max(0.0).sqrt(),
        );
        let (cos_x, sin_x) = cos_sub_clamped(sin_w, cos_w, sin_o, cos_o);
        let (cos_emit, _) = cos_sub_clamped(sin_x, cos_x, sin_b, cos_b);
        if cos_emit <= 0.0 {
            return 0.0;
        }
        // Receiver side: the angle between n and the direction to the emitters, less θ_b.
        let cos_i = n.dot(-wi);
        let sin_i = (1.0 - cos_i * cos_i).max(0.0).sqrt();
        let (cos_recv, _) = cos_sub_clamped(sin_i, cos_i, sin_b, cos_b);
        if cos_recv <= 0.0 {
            return 0.0;
        }
        self.phi * cos_emit * cos_recv / d2
    }
}

/// The probability of descending into the first child, from the two importances: proportional
/// to them, but never 0 or 1 when both are positive — in f32 a ratio of 1e-8 would round away
/// and an emitter that can light the point would get probability 0 (a bias).
#[inline]
fn first_child_probability(ia: f32, ib: f32) -> f32 {
    const EPS: f32 = 1e-6;
    let p = ia / (ia + ib);
    if ia > 0.0 && ib > 0.0 {
        p.clamp(EPS, 1.0 - EPS)
    } else {
        p
    }
}

/// `cos(max(0, a − b))` and its sine, from the sines and cosines of `a` and `b`.
#[inline]
fn cos_sub_clamped(sin_a: f32, cos_a: f32, sin_b: f32, cos_b: f32) -> (f32, f32) {
    if cos_a > cos_b {
        return (1.0, 0.0);
    }
    let c = cos_a * cos_b + sin_a * sin_b;
    let s = (sin_a * cos_b - cos_a * sin_b).max(0.0);
    (c, s)
}

#[derive(Clone, Copy, Debug)]
enum Node {
    Leaf { bounds: LightBounds, emitter: u32 },
    Inner { bounds: LightBounds, second: u32 },
}

impl Node {
    fn bounds(&self) -> &LightBounds {
        match self {
            Node::Leaf { bounds, .. } | Node::Inner { bounds, .. } => bounds,
        }
    }
}

/// The tree; nodes in depth-first order (an inner node's first child follows it).
#[derive(Clone, Debug)]
pub struct LightTree {
    nodes: Vec<Node>,
}

impl LightTree {
    pub fn build(emitters: &[Emitter]) -> LightTree {
        let mut items: Vec<(u32, LightBounds, Vec3A)> = emitters
            .iter()
            .enumerate()
            .map(|(i, e)| (i as u32, LightBounds::of(e), e.centroid))
            .collect();
        let mut nodes = Vec::with_capacity(2 * items.len());
        if !items.is_empty() {
            build(&mut items, &mut nodes);
        }
        LightTree { nodes }
    }

    /// Choose an emitter with `u` for a point `p` (unit normal `n` facing the side being
    /// shaded): the emitter and its probability (a discrete pmf). `None` when the descent
    /// reaches bounds that show no emitter below can light `p` (so the pmf of the emitters sums
    /// to at most 1; what is missing is the probability of choosing none, which loses nothing).
    pub fn sample(&self, p: Vec3A, n: Vec3A, mut u: f32) -> Option<(usize, f32)> {
        let mut i = 0usize;
        let mut pmf = 1.0f32;
        if self.nodes.is_empty() || self.nodes[0].bounds().importance(p, n) <= 0.0 {
            return None;
        }
        loop {
            match self.nodes[i] {
                Node::Leaf { emitter, .. } => return Some((emitter as usize, pmf)),
                Node::Inner { second, .. } => {
                    let (a, b) = (i + 1, second as usize);
                    let ia = self.nodes[a].bounds().importance(p, n);
                    let ib = self.nodes[b].bounds().importance(p, n);
                    if ia <= 0.0 && ib <= 0.0 {
                        // The children's tighter bounds show none of these can light p.
                        return None;
                    }
                    let pa = first_child_probability(ia, ib);
                    if u < pa {
                        u = (u / pa).min(1.0 - f32::EPSILON / 2.0);
                        pmf *= pa;
                        i = a;
                    } else {
                        u = ((u - pa) / (1.0 - pa)).clamp(0.0, 1.0 - f32::EPSILON / 2.0);
                        pmf *= 1.0 - pa;
                        i = b;
                    }
                }
            }
        }
    }

    /// The probability that [`sample`](Self::sample) picks `emitter` at `p` (for tests):
    /// walks every root-to-leaf path.
    pub fn pmf(&self, p: Vec3A, n: Vec3A, emitter: usize) -> f32 {
        fn walk(
            t: &LightTree,
            i: usize,
            p: Vec3A,
            n: Vec3A,
            target: usize,
            pmf: f32,
        ) -> Option<f32> {
            match t.nodes[i] {
                Node::Leaf { emitter, .. } => (emitter as usize == target).then_some(pmf),
                Node::Inner { second, .. } => {
                    let ia = t.nodes[i + 1].bounds().importance(p, n);
                    let ib = t.nodes[second as usize].bounds().importance(p, n);
                    if ia <= 0.0 && ib <= 0.0 {
                        return Some(0.0).filter(|_| contains(t, i, target));
                    }
                    let pa = first_child_probability(ia, ib);
                    walk(t, i + 1, p, n, target, pmf * pa)
                        .or_else(|| walk(t, second as usize, p, n, target, pmf * (1.0 - pa)))
                }
            }
        }
        fn contains(t: &LightTree, i: usize, target: usize) -> bool {
            match t.nodes[i] {
                Node::Leaf { emitter, .. } => emitter as usize == target,
                Node::Inner { second, .. } => {
                    contains(t, i + 1, target) || contains(t, second as usize, target)
                }
            }
        }
        if self.nodes.is_empty() || self.nodes[0].bounds().importance(p, n) <= 0.0 {
            return 0.0;
        }
        walk(self, 0, p, n, emitter, 1.0).unwrap_or(0.0)
    }
}

impl LightSampler for LightTree {
    // Out of line: the descent is long, and the path loop inlines the other samplers' choice
    // through `TriangleSampler`'s dispatch.
    #[inline(never)]
    fn sample(&self, emitters: &[Emitter], p: Vec3A, n: Vec3A, u: f32) -> Option<LightChoice> {
        if emitters.is_empty() {
            return None;
        }
        let (emitter, pmf) = LightTree::sample(self, p, n, u)?;
        Some(LightChoice { emitter, pmf })
    }

    fn pmf(&self, _emitters: &[Emitter], p: Vec3A, n: Vec3A, s: usize) -> f32 {
        LightTree::pmf(self, p, n, s)
    }
}

/// Build the subtree of `items` at the end of `nodes`; returns its bounds. Splits at the median
/// centroid along the widest axis of the centroids' bounds.
fn build(items: &mut [(u32, LightBounds, Vec3A)], nodes: &mut Vec<Node>) -> LightBounds {
    if items.len() == 1 {
        let (emitter, bounds, _) = items[0];
        nodes.push(Node::Leaf { bounds, emitter });
        return bounds;
    }
    let (mut lo, mut hi) = (items[0].2, items[0].2);
    for (_, _, c) in items.iter() {
        lo = lo.min(*c);
        hi = hi.max(*c);
    }
    let extent = hi - lo;
    let axis = if extent.x >= extent.y && extent.x >= extent.z {
        0
    } else if extent.y >= extent.z {
        1
    } else {
        2
    };
    let mid = items.len() / 2;
    items.select_nth_unstable_by(mid, |a, b| a.2[axis].total_cmp(&b.2[axis]));
    let at = nodes.len();
    nodes.push(Node::Leaf {
        bounds: items[0].1,
        emitter: 0,
    }); // placeholder
    let (left, right) = items.split_at_mut(mid);
    let a = build(left, nodes);
    let second = nodes.len() as u32;
    let b = build(right, nodes);
    let bounds = LightBounds::union(&a, &b);
    nodes[at] = Node::Inner { bounds, second };
    bounds
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Triangle;
    use glam::vec3a;

    fn emitter(shape: Triangle, le: f32) -> Emitter {
        Emitter::new(0, shape, shape.normal().unwrap(), Vec3A::splat(le))
    }

    /// A grid of small emitters facing in varied directions, powers over six decades.
    fn grid() -> Vec<Emitter> {
        let mut out = Vec::new();
        for i in 0..40 {
            let x = (i % 8) as f32 * 1.5 - 6.0;
            let z = (i / 8) as f32 * 1.5 - 3.0;
            let y = 3.0 + (i % 3) as f32 * 0.3;
            let (a, b, c) = (vec3a(x, y, z), vec3a(x + 0.2, y, z), vec3a(x, y, z + 0.2));
            // Mostly facing down, a few facing up or sideways.
            let t = match i % 5 {
                0 => Triangle::new(a, c, b + vec3a(0.0, 0.1, 0.0)),
                1 => Triangle::new(a, b, c),
                _ => Triangle::new(a, b, c + vec3a(0.0, 0.0, 0.0)),
            };
            out.push(emitter(t, 10f32.powi(i % 7 - 3)));
        }
        out
    }

    #[test]
    fn pmf_sums_to_at_most_one_and_agrees_with_the_sampler() {
        let emitters = grid();
        let tree = LightTree::build(&emitters);
        for (p, n, full) in [
            (vec3a(0.3, 0.0, 0.2), Vec3A::Y, true),
            (vec3a(-5.0, 1.0, 2.0), vec3a(0.6, 0.8, 0.0), true),
            // Above the downward lights and facing down: most emitters cannot light it.
            (vec3a(0.0, 3.1, 0.0), -Vec3A::Y, false),
        ] {
            let sum: f32 = (0..emitters.len()).map(|s| tree.pmf(p, n, s)).sum();
            assert!(sum <= 1.0 + 1e-4, "sum {sum} at {p}");
            if full {
                assert!((sum - 1.0).abs() < 1e-4, "sum {sum} at {p}");
            }
            let m = 200_000;
            let mut counts = vec![0usize; emitters.len()];
            let mut none = 0usize;
            for j in 0..m {
                match tree.sample(p, n, (j as f32 + 0.5) / m as f32) {
                    Some((s, pmf)) => {
                        assert!((pmf - tree.pmf(p, n, s)).abs() <= 1e-5 * pmf.max(1e-12));
                        counts[s] += 1;
                    }
                    None => none += 1,
                }
            }
            assert!(
                (none as f32 / m as f32 - (1.0 - sum)).abs() < 2e-3,
                "P(none) {} vs {}",
                none as f32 / m as f32,
                1.0 - sum
            );
            for (s, c) in counts.iter().enumerate() {
                let expect = tree.pmf(p, n, s);
                assert!(
                    (*c as f32 / m as f32 - expect).abs() < 2e-3,
                    "emitter {s}: {} vs {expect}",
                    *c as f32 / m as f32
                );
            }
        }
    }

    #[test]
    fn every_emitter_that_can_light_a_point_has_positive_probability() {
        let emitters = grid();
        let tree = LightTree::build(&emitters);
        let mut checked = 0;
        for k in 0..200 {
            let p = vec3a(
                (k % 13) as f32 - 6.0,
                (k % 7) as f32 * 0.6,
                (k % 11) as f32 * 0.7 - 3.5,
            );
            let n = vec3a(((k * 7) % 5) as f32 - 2.0, 1.0, ((k * 3) % 5) as f32 - 2.0).normalize();
            for (s, e) in emitters.iter().enumerate() {
                // Can some point of the emitter light p? (in front of the emitter, above p's plane)
                let front = (p - e.centroid).dot(e.normal) > 1e-4;
                let above = e.shape.p.iter().any(|v| (*v - p).dot(n) > 1e-4);
                if front && above {
                    checked += 1;
                    assert!(
                        tree.pmf(p, n, s) > 0.0,
                        "emitter {s} can light {p} but has pmf 0"
                    );
                }
            }
        }
        assert!(checked > 1000);
    }

    #[test]
    fn cone_union_holds_both_cones() {
        let a = Cone {
            w: Vec3A::Y,
            cos_theta: 0.9,
        };
        let b = Cone {
            w: vec3a(1.0, 0.2, 0.0).normalize(),
            cos_theta: 0.95,
        };
        let u = Cone::union(a, b);
        for c in [a, b] {
            let theta = c.w.dot(u.w).clamp(-1.0, 1.0).acos() + c.cos_theta.acos();
            assert!(theta <= u.cos_theta.clamp(-1.0, 1.0).acos() + 1e-4);
        }
    }
}
