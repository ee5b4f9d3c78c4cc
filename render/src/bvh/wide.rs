//! The CWBVH node test for all 8 children at once, with AVX2 where the CPU has it.
//!
//! obvhs's own test (SSE) takes the 8 children in two groups of 4 and converts each quantized
//! plane to a float one byte at a time. This one widens the 8 bytes of a plane in one
//! instruction and tests the 8 slabs together. It computes exactly what obvhs's does, lane for
//! lane: the same products and sums (no fused multiply-add), the same operand order in every
//! `min` and `max` (they differ on NaN), the same clamps, and `tmin <= tmax`. So the hit mask,
//! the traversal and the rendered bits do not depend on which of the two a machine runs.

use glam::Vec3A;
use obvhs::{cwbvh::node::CwBvhNode, ray::Ray};

/// obvhs's lower clamp of a child's entry distance (its `cwbvh::node::EPSILON`, not public).
const ENTRY_EPSILON: f32 = 0.0001;

/// Whether this CPU can run [`intersect_avx2`] and the traversals compiled with it: AVX2, and
/// the bit instructions every AVX2 CPU has (the traversal counts bits and finds the highest
/// one at every step; without `popcnt` a count takes a dozen instructions).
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

/// The children of `node` that `ray` enters before its `tmax`, as obvhs's traversal wants them
/// (its `CwBvhNode::intersect_ray`): internal children's bits in the high byte at their
/// traversal priority for the ray's octant `oct_inv4`, leaf children's primitive bits below.
///
/// # Safety
/// The CPU must have AVX2 and the bit instructions ([`has_avx2`]).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,popcnt,lzcnt,bmi1,bmi2")]
#[inline]
pub unsafe fn intersect_avx2(node: &CwBvhNode, ray: &Ray, oct_inv4: u32) -> u32 {
    use std::arch::x86_64::*;

    let adj_ray_dir_inv = node.compute_extent() * ray.inv_direction;
    let adj_ray_origin = (Vec3A::from(node.p) - ray.origin) * ray.inv_direction;
    let widen = |q: &[u8; 8]| {
        // Eight bytes, zero-extended to eight i32 and converted (exactly) to f32.
        // SAFETY: `q` is 8 readable bytes, all that the load reads.
        let bytes = unsafe { _mm_loadl_epi64(q.as_ptr() as *const __m128i) };
        _mm256_cvtepi32_ps(_mm256_cvtepu8_epi32(bytes))
    };
    let slab = |lo: &[u8; 8], hi: &[u8; 8], negative: bool, scale: f32, offset: f32| {
        let (near, far) = if negative { (hi, lo) } else { (lo, hi) };
        let (scale, offset) = (_mm256_set1_ps(scale), _mm256_set1_ps(offset));
        (
            _mm256_add_ps(_mm256_mul_ps(widen(near), scale), offset),
            _mm256_add_ps(_mm256_mul_ps(widen(far), scale), offset),
        )
    };
    let (tmin_x, tmax_x) = slab(
        &node.child_min_x,
        &node.child_max_x,
        ray.direction.x < 0.0,
        adj_ray_dir_inv.x,
        adj_ray_origin.x,
    );
    let (tmin_y, tmax_y) = slab(
        &node.child_min_y,
        &node.child_max_y,
        ray.direction.y < 0.0,
        adj_ray_dir_inv.y,
        adj_ray_origin.y,
    );
    let (tmin_z, tmax_z) = slab(
        &node.child_min_z,
        &node.child_max_z,
        ray.direction.z < 0.0,
        adj_ray_dir_inv.z,
        adj_ray_origin.z,
    );
    let tmin = _mm256_max_ps(tmin_x, _mm256_max_ps(tmin_y, tmin_z));
    let tmax = _mm256_min_ps(tmax_x, _mm256_min_ps(tmax_y, tmax_z));
    let tmin = _mm256_max_ps(tmin, _mm256_set1_ps(ENTRY_EPSILON));
    let tmax = _mm256_min_ps(tmax, _mm256_set1_ps(ray.tmax));
    let entered = _mm256_castps_si256(_mm256_cmp_ps::<_CMP_LE_OS>(tmin, tmax));

    // Each entered child's bits shifted to its place, all 8 at once, then OR-ed together.
    let (child_bits8, bit_index8) = node.get_child_and_index_bits(oct_inv4);
    let lanes = |x: u64| _mm256_cvtepu8_epi32(_mm_cvtsi64_si128(x as i64));
    let placed = _mm256_and_si256(
        _mm256_sllv_epi32(lanes(child_bits8), lanes(bit_index8)),
        entered,
    );
    let half = _mm_or_si128(
        _mm256_castsi256_si128(placed),
        _mm256_extracti128_si256::<1>(placed),
    );
    let pair = _mm_or_si128(half, _mm_shuffle_epi32::<0b01_00_11_10>(half));
    _mm_cvtsi128_si32(_mm_or_si128(pair, _mm_shuffle_epi32::<0b10_11_00_01>(pair))) as u32
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::vec3a;
    use obvhs::{BvhBuildParams, cwbvh::builder::build_cwbvh_from_tris, triangle::Triangle};
    use std::time::Duration;

    /// Every node against rays from everywhere, including axis-parallel, zero-component and
    /// short ones: the mask is obvhs's, bit for bit. Half the triangles tile the plane y = 0,
    /// as walls and floors do, so that many children are flat boxes whose entry and exit
    /// distances are equal (where `<=` and `<` differ).
    #[test]
    fn the_wide_test_is_obvhs_test_bit_for_bit() {
        if !has_avx2() {
            eprintln!("no AVX2 on this CPU: nothing to compare");
            return;
        }
        let mut next = crate::bvh::lcg(0x9e37_79b9_7f4a_7c15u64);
        let mut tris = Vec::new();
        for i in 0..40 {
            for j in 0..40 {
                let (x, z) = (i as f32 - 20.0, j as f32 - 20.0);
                tris.push(Triangle {
                    v0: vec3a(x, 0.0, z),
                    v1: vec3a(x + 1.0, 0.0, z),
                    v2: vec3a(x, 0.0, z + 1.0),
                });
            }
        }
        for _ in 0..1600 {
            let c = vec3a(next(), next(), next()) * 20.0 - 10.0;
            let e = |n: &mut dyn FnMut() -> f32| vec3a(n(), n(), n()) - 0.5;
            tris.push(Triangle {
                v0: c,
                v1: c + e(&mut next),
                v2: c + e(&mut next),
            });
        }
        let bvh = build_cwbvh_from_tris(
            &tris,
            BvhBuildParams::fast_build(),
            &mut Duration::default(),
        );
        let mut compared = 0;
        for r in 0..400 {
            let origin = vec3a(next(), next(), next()) * 30.0 - 15.0;
            let mut dir = vec3a(next(), next(), next()) - 0.5;
            match r % 5 {
                0 => dir = vec3a(dir.x, 0.0, 0.0),
                1 => dir.y = 0.0,
                _ => {}
            }
            let dir = dir.normalize_or(Vec3A::X);
            let tmax = if r % 3 == 0 { 2.0 } else { f32::INFINITY };
            let ray = Ray::new(origin, dir, 0.0, tmax);
            let oct_inv4 = {
                let t = bvh.new_traversal(ray.direction);
                t.oct_inv4
            };
            for node in &bvh.nodes {
                let ours = unsafe { intersect_avx2(node, &ray, oct_inv4) };
                assert_eq!(ours, node.intersect_ray(&ray, oct_inv4), "{node:?} {ray:?}");
                compared += 1;
            }
        }
        assert!(compared > 100_000, "{compared}");
    }
}
