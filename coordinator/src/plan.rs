//! The plan of a job: tiles × sample batches, a pure function of the job's settings.
//! Batch `pass` of a tile covers the sample range `[pass · batch_spp, min((pass + 1) · batch_spp,
//! spp))` of each of its pixels. Batches are handed out pass-major, so a stopped render is
//! uniformly converged.

use std::collections::HashMap;
use std::ops::Range;

use tessera_worker::Tile;
use tessera_worker::film::plan_tiles;

/// A batch: one tile, one pass.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct BatchId {
    pub tile: u32,
    pub pass: u32,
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

    /// The sample range of pass `pass`.
    pub fn samples(&self, pass: u32) -> Range<u32> {
        let begin = pass * self.batch_spp;
        begin..(begin + self.batch_spp).min(self.spp)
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
