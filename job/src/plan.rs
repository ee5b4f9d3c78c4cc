//! The plan of a job: tiles × sample batches, a pure function of the job's settings.
//! Batch `pass` of a tile covers the sample range `[pass · batch_spp, min((pass + 1) · batch_spp,
//! spp))` of each of its pixels. Batches are handed out pass-major, so a stopped render is
//! uniformly converged.

use std::collections::HashMap;
use std::ops::Range;

use crate::film::{Tile, plan_tiles};

/// Default tile side in pixels.
pub const DEFAULT_TILE: u32 = 32;
/// Default samples per pixel in one batch.
pub const DEFAULT_BATCH_SPP: u32 = 16;
/// The most batches a job may have (one bit each while it runs).
pub const MAX_BATCHES: usize = 1 << 30;

/// A batch: one tile, one pass.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct BatchId {
    pub tile: u32,
    pub pass: u32,
}

/// What a worker is asked to render: samples `samples` of every pixel of `tile`, for batch `id`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct WorkItem {
    pub id: BatchId,
    pub tile: Tile,
    pub samples: Range<u32>,
}

impl WorkItem {
    /// Camera samples in the item: pixels × samples per pixel.
    pub fn sample_count(&self) -> u64 {
        self.tile.pixel_count() as u64 * self.samples.len() as u64
    }
}

#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Plan {
    pub tiles: Vec<Tile>,
    pub spp: u32,
    pub batch_spp: u32,
    pub passes: u32,
    /// Batches whose first samples are already in the film (a job resumed with more samples
    /// whose old last pass was shorter): batch → its first sample still to render.
    pub partial: HashMap<BatchId, u32>,
}

impl Plan {
    /// `tile_size` and `batch_spp` are at least 1 (the caller checks).
    pub fn new(width: u32, height: u32, tile_size: u32, spp: u32, batch_spp: u32) -> Plan {
        let batch_spp = batch_spp.max(1);
        Plan {
            tiles: plan_tiles(width, height, tile_size),
            spp,
            batch_spp,
            passes: spp.div_ceil(batch_spp),
            partial: HashMap::new(),
        }
    }

    /// The samples batch `b` still has to render: its pass's range, less any already-covered
    /// start.
    pub fn batch_range(&self, b: BatchId) -> Range<u32> {
        let nominal = self.samples(b.pass);
        self.partial
            .get(&b)
            .map_or(nominal.clone(), |&start| start..nominal.end)
    }

    /// The sample range of pass `pass` (empty past the last pass). In u64, so that no sum wraps
    /// near `u32::MAX`.
    pub fn samples(&self, pass: u32) -> Range<u32> {
        let begin = (pass as u64 * self.batch_spp as u64).min(self.spp as u64);
        let end = (begin + self.batch_spp as u64).min(self.spp as u64);
        begin as u32..end as u32
    }

    /// What batch `b` asks a worker to render.
    pub fn work_item(&self, b: BatchId) -> WorkItem {
        WorkItem {
            id: b,
            tile: self.tiles[b.tile as usize],
            samples: self.batch_range(b),
        }
    }

    pub fn batch_count(&self) -> usize {
        self.tiles.len() * self.passes as usize
    }

    /// Dense index of a batch, pass-major (the hand-out order).
    pub fn index(&self, b: BatchId) -> usize {
        b.pass as usize * self.tiles.len() + b.tile as usize
    }

    /// The batch at dense index `i` (the inverse of [`index`](Self::index)).
    pub fn batch_at(&self, i: usize) -> BatchId {
        let n = self.tiles.len();
        BatchId {
            tile: (i % n) as u32,
            pass: (i / n) as u32,
        }
    }

    pub fn contains(&self, b: BatchId) -> bool {
        (b.tile as usize) < self.tiles.len() && b.pass < self.passes
    }

    /// Every batch, pass-major: each tile's batch k before any tile's batch k + 1.
    pub fn order(&self) -> impl Iterator<Item = BatchId> + '_ {
        (0..self.passes).flat_map(move |pass| {
            (0..self.tiles.len() as u32).map(move |tile| BatchId { tile, pass })
        })
    }

    /// Samples of one batch over all its pixels.
    pub fn batch_samples(&self, b: BatchId) -> u64 {
        self.tiles[b.tile as usize].pixel_count() as u64 * self.batch_range(b).len() as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn batches_split_the_samples_with_no_gap_or_overlap() {
        for (spp, batch) in [(64, 16), (10, 3), (1, 16), (17, 17), (100, 1)] {
            let plan = Plan::new(40, 30, 16, spp, batch);
            let mut next = 0;
            for pass in 0..plan.passes {
                let r = plan.samples(pass);
                assert_eq!(r.start, next);
                assert!(!r.is_empty());
                next = r.end;
            }
            assert_eq!(next, spp, "spp {spp} batch {batch}");
        }
    }

    #[test]
    fn sample_ranges_do_not_wrap_near_the_largest_spp() {
        let plan = Plan::new(1, 1, 1, u32::MAX, (1 << 31) + 1);
        assert_eq!(plan.passes, 2);
        assert_eq!(plan.samples(0), 0..(1 << 31) + 1);
        assert_eq!(plan.samples(1), (1 << 31) + 1..u32::MAX);
        assert!(plan.samples(2).is_empty());
    }

    #[test]
    fn order_is_pass_major_and_covers_every_batch_once() {
        let plan = Plan::new(50, 20, 16, 40, 16);
        let order: Vec<_> = plan.order().collect();
        assert_eq!(order.len(), plan.batch_count());
        for (i, b) in order.iter().enumerate() {
            assert_eq!(plan.index(*b), i);
            assert_eq!(plan.batch_at(i), *b);
        }
        assert!(order.windows(2).all(|w| w[0].pass <= w[1].pass));
    }
}
