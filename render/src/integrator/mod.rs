//! The path-traced estimator of `L(p, o) = Le(p, o) + L_direct(p, o) + L_indirect(p, o)`
//! (docs/estimator.md), in pbrt-v4's `PathIntegrator` shape: [`path::radiance`] follows a path,
//! [`direct::estimate_direct`] samples one emitter at each vertex (its shadow ray is a
//! [`Visibility`]), [`roulette`] ends paths without bias. `simple` (behind the `testing` feature, as are the other test oracles) is the plain
//! reference the production estimator is tested against. Imports no I/O, no async.

pub mod direct;
pub mod path;
pub mod roulette;
#[cfg(any(test, feature = "testing"))]
pub mod simple;
pub mod surface;
pub mod visibility;
// The visibility term's test oracles: compiled for tests and investigations only (the `testing`
// feature), so the shipped estimator carries none of them.
#[cfg(any(test, feature = "testing"))]
pub mod visibility_reference;

pub use path::{radiance, radiance_with};
pub use visibility::{BvhVisibility, Visibility};
#[cfg(any(test, feature = "testing"))]
pub use visibility_reference::ExactVisibility;
