//! Where paths stop (docs/estimator.md §5): after a few segments a path goes on with
//! probability `P` and its throughput is divided by `P`, which leaves the expectation unchanged.

use glam::Vec3A;

/// Path segments before Russian roulette may end a path (Mitsuba's `rr_depth` default; measured
/// best for efficiency among 3, 4, 5, 7, 10 on the Cornell box).
pub const RR_START_DEPTH: u32 = 5;
/// Bounds of the survival probability `P = clamp(max β, RR_MIN, RR_MAX)`. The upper bound is
/// close to 1 on purpose: a survivor's throughput grows by ρ/P at each bounce, so its variance
/// stays finite only while ρ²/P < 1; a bound of 0.95 (a common choice) gives scenes of albedo
/// 0.99 infinite variance. Just under 1 it still ends every path of a closed ρ = 1 scene.
pub const RR_MIN: f32 = 0.05;
pub const RR_MAX: f32 = 0.999;
/// The survival probability `P` of Russian roulette at throughput `beta`, from `u` in [0, 1):
/// `Some(P)` if the path goes on (its throughput is then divided by `P`), `None` if it ends.
#[inline]
pub fn russian_roulette(beta: Vec3A, u: f32) -> Option<f32> {
    let survive = beta.max_element().clamp(RR_MIN, RR_MAX);
    (u < survive).then_some(survive)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn survival_follows_the_throughput_within_its_bounds() {
        assert_eq!(russian_roulette(Vec3A::splat(0.5), 0.49), Some(0.5));
        assert_eq!(russian_roulette(Vec3A::splat(0.5), 0.5), None);
        assert_eq!(
            russian_roulette(Vec3A::new(0.0, 0.0, 0.001), 0.04),
            Some(RR_MIN)
        );
        assert_eq!(russian_roulette(Vec3A::splat(7.0), 0.9985), Some(RR_MAX));
        assert_eq!(russian_roulette(Vec3A::splat(7.0), 0.9995), None);
    }
}
