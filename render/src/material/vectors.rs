//! Test support: checking a model against the values Mitsuba 3 itself computes (its `eval` is
//! `f · cosθ` of the outgoing direction, ours `f`; Mitsuba's `wi` is our `wo`).

use glam::Vec3A;

use super::bsdf::{BsdfSample, BsdfValue};

/// `a` within `rel` of `b`, relative to `b`'s largest channel.
pub fn close(a: Vec3A, b: Vec3A, rel: f32) -> bool {
    (a - b).abs().max_element() <= rel * b.abs().max_element().max(1e-6)
}

/// One of Mitsuba's evaluations: (wo, wi, its eval = f·cosθi, its pdf).
pub type EvalRow = ([f32; 3], [f32; 3], [f32; 3], f32);

/// `f · cosθi` and the pdf of every row within 1e-4 (relative) of Mitsuba's.
pub fn check_eval(
    rows: &[EvalRow],
    f: impl Fn(Vec3A, Vec3A) -> BsdfValue,
    pdf: impl Fn(Vec3A, Vec3A) -> f32,
) {
    for &(wo, wi, eval, expected_pdf) in rows {
        let (wo, wi) = (Vec3A::from(wo), Vec3A::from(wi));
        let got = f(wo, wi).value() * wi.z.max(0.0);
        assert!(
            close(got, Vec3A::from(eval), 1e-4),
            "{wo} {wi}: {got} vs {eval:?}"
        );
        let p = pdf(wo, wi);
        assert!(
            (p - expected_pdf).abs() <= 1e-4 * expected_pdf.max(1e-6),
            "{wo} {wi}: pdf {p} vs {expected_pdf}"
        );
    }
}

/// A sample against Mitsuba's: its direction within `direction_tolerance`, its pdf and weight
/// within `relative` of Mitsuba's.
pub fn check_sample(
    s: &BsdfSample,
    wi: [f32; 3],
    pdf: f32,
    weight: [f32; 3],
    direction_tolerance: f32,
    relative: f32,
) {
    assert!(
        (s.wi - Vec3A::from(wi)).length() < direction_tolerance,
        "{} vs {wi:?}",
        s.wi
    );
    assert!(
        (s.pdf - pdf).abs() <= relative * pdf,
        "pdf {} vs {pdf}",
        s.pdf
    );
    assert!(
        close(s.weight, Vec3A::from(weight), relative),
        "{} vs {weight:?}",
        s.weight
    );
}
