//! The interface of an emitter-choosing strategy: `sample` and `pmf`.

use glam::Vec3A;

use super::emitter::Emitter;

/// The emitter chosen and the probability of choosing it (a discrete pmf, no measure).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightChoice {
    pub emitter: usize,
    pub pmf: f32,
}

/// A strategy for choosing the one emitter of direct lighting at a shading point `p` whose
/// unit normal `n` faces the side being shaded.
pub trait LightSampler {
    /// Choose an emitter with `u` in [0, 1); `None` when no emitter can light `p`.
    fn sample(&self, emitters: &[Emitter], p: Vec3A, n: Vec3A, u: f32) -> Option<LightChoice>;

    /// `pmf(s | p)`: the probability that [`sample`](Self::sample) picks emitter `s` at `p`.
    fn pmf(&self, emitters: &[Emitter], p: Vec3A, n: Vec3A, s: usize) -> f32;
}
