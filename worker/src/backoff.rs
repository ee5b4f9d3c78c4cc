//! Capped exponential backoff with jitter, for reconnecting to a coordinator that went away.

use std::time::Duration;

const BACKOFF_MIN: Duration = Duration::from_millis(100);
const BACKOFF_MAX: Duration = Duration::from_secs(5);

/// Capped exponential backoff with jitter.
pub(crate) struct Backoff {
    next: Duration,
    state: u64,
}

impl Backoff {
    pub(crate) fn new() -> Backoff {
        // Workers started together (a container fleet, where every pid is 1) must not back off
        // in lockstep: seed from the OS's entropy, which std's hasher keys are drawn from.
        use std::hash::{BuildHasher, Hasher};
        let mut h = std::collections::hash_map::RandomState::new().build_hasher();
        h.write_u32(std::process::id());
        Backoff {
            next: BACKOFF_MIN,
            state: h.finish() | 1,
        }
    }

    pub(crate) fn reset(&mut self) {
        self.next = BACKOFF_MIN;
    }

    /// The next wait: uniform in [d/2, d], d doubling up to the cap.
    pub(crate) fn wait(&mut self) -> Duration {
        self.state = tessera_render::sampler::mix64(self.state.wrapping_add(0x9e37_79b9_7f4a_7c15));
        let jitter = 0.5 + 0.5 * (self.state >> 11) as f64 / (1u64 << 53) as f64;
        let d = self.next.mul_f64(jitter);
        self.next = (self.next * 2).min(BACKOFF_MAX);
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn waits_double_up_to_the_cap_with_jitter_and_reset() {
        let mut b = Backoff::new();
        let mut nominal = BACKOFF_MIN;
        for _ in 0..10 {
            let w = b.wait();
            assert!(w >= nominal / 2 && w <= nominal, "{w:?} for {nominal:?}");
            nominal = (nominal * 2).min(BACKOFF_MAX);
        }
        b.reset();
        assert!(b.wait() <= BACKOFF_MIN);
        // Two workers started at once do not wait in lockstep.
        let (mut a, mut c) = (Backoff::new(), Backoff::new());
        let same = (0..8).filter(|_| a.wait() == c.wait()).count();
        assert!(same < 8);
    }
}
