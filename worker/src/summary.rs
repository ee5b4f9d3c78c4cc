//! What a worker did: why it stopped, and what it rendered.

use std::time::Instant;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    /// The coordinator said the job is complete.
    JobDone,
    /// Ctrl-C: the batches in hand were finished (first Ctrl-C) or abandoned (second).
    Interrupted,
    /// `--prefetch`: the job's bundle is in the cache.
    Prefetched,
}

#[derive(Debug, Clone)]
pub struct WorkerSummary {
    pub reason: StopReason,
    pub batches: u64,
    pub samples: u64,
    /// Seconds since the worker started.
    pub seconds: f64,
    /// Seconds the render threads spent rendering, summed over threads.
    pub render_seconds: f64,
}

impl WorkerSummary {
    /// The share of the render threads' time spent rendering (the rest waited for work, for
    /// the scene or for the coordinator).
    pub fn busy(&self, threads: usize) -> f64 {
        self.render_seconds / (self.seconds * threads.max(1) as f64).max(1e-9)
    }
}

/// What a worker rendered, over all its sessions.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Totals {
    pub(crate) batches: u64,
    pub(crate) samples: u64,
    pub(crate) render_seconds: f64,
}

impl Totals {
    pub(crate) fn summary(self, reason: StopReason, start: Instant) -> WorkerSummary {
        WorkerSummary {
            reason,
            batches: self.batches,
            samples: self.samples,
            seconds: start.elapsed().as_secs_f64(),
            render_seconds: self.render_seconds,
        }
    }
}
