//! The coordinator's state machine for one job: the queue of batches, leases, workers, and the
//! merged film. No networking here; time is passed in, so every rule is testable.
//!
//! Rules:
//! - Batches are handed out pass-major. A lease is sized to about [`LEASE_TARGET`] of the
//!   worker's own measured throughput.
//! - A lease lives while its worker does: every call from the worker (heartbeats above all)
//!   extends it; a worker the farm finds silent for [`WORKER_TIMEOUT`] is lost
//!   ([`JobState::expire_worker`]) and its leases go back to the front of the queue. Which
//!   workers exist, their names and ids, and telling them there is no more work are the farm's
//!   (`farm.rs`).
//! - Near the end, a worker about to run out of work (no more batches in hand than threads)
//!   may get a duplicate of an outstanding batch (a backup task); the first result wins.
//!   Results are deterministic, so the duplicate is harmless.
//! - A result is merged once; a late or duplicate one is dropped and counted. A result from a
//!   worker that never held the batch, or with bad sums, is rejected and never merged; a batch
//!   whose sums were bad goes back to the front of the queue.
//! - Sums are integers, so merging in arrival order gives the same bits as any other order.

use std::collections::{HashMap, HashSet, VecDeque};
use std::time::{Duration, Instant};

use tessera_job::Film;
use tessera_job::PathStats;
use tessera_job::PixelSum;
use tessera_job::sums::{SumsError, decode_sums_into};

use tessera_job::{BatchId, Plan};

use crate::events::Event;

/// How much work one lease aims to hold, at the worker's measured throughput.
pub const LEASE_TARGET: Duration = Duration::from_millis(1500);
/// A worker that has not called for this long is lost; its leases expire.
pub const WORKER_TIMEOUT: Duration = Duration::from_secs(5);
/// The most batches one lease may hold.
pub const MAX_LEASE_BATCHES: usize = 4096;
/// The most workers a coordinator keeps at once: joins beyond are refused, so a flood of joins
/// cannot grow its memory (silent workers are dropped after [`WORKER_TIMEOUT`]).
pub const MAX_WORKERS: usize = 4096;
/// How many workers may hold the same outstanding batch (the original and one backup).
const MAX_HOLDERS: usize = 2;

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RequestError {
    #[error("unknown worker id {0:?} (join first)")]
    UnknownWorker(String),
    #[error("no job {0:?} on this coordinator")]
    NoSuchJob(String),
    #[error("too many workers ({0}); try again later")]
    TooManyWorkers(usize),
    #[error("batch (tile {}, pass {}) does not exist in this job", .0.tile, .0.pass)]
    NoSuchBatch(BatchId),
    #[error("batch (tile {}, pass {}) was never leased to this worker", .0.tile, .0.pass)]
    NotLeased(BatchId),
    #[error("batch (tile {}, pass {}): {}", .0.tile, .0.pass, .1)]
    BadSums(BatchId, SumsError),
}

#[derive(Debug)]
struct Worker {
    last_seen: Instant,
    /// Batches this worker holds a lease on.
    leased: HashSet<BatchId>,
    samples_per_second: f64,
    /// Render threads, as the worker said when it joined (at least 1).
    threads: u32,
}

/// What a submission did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SubmitOutcome {
    Merged,
    /// The batch was merged already: dropped.
    Duplicate,
}

/// A lease handed out.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LeaseOutcome {
    pub batches: Vec<BatchId>,
    pub job_done: bool,
}

/// A worker as the coordinator sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct WorkerStatus {
    pub id: String,
    pub name: String,
    pub address: String,
    pub threads: u32,
    /// Its own measure of its rendering throughput, camera samples per second (0: not yet).
    pub samples_per_second: f64,
    /// Batches it holds a lease on.
    pub batches_held: usize,
    /// Its render threads' share of time spent rendering, as it last said (0..=1).
    pub busy: f64,
    /// Seconds since its last call.
    pub silent_secs: f64,
}

/// Counters for the report.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct JobCounters {
    pub merged: u64,
    pub duplicates_dropped: u64,
    pub rejected: u64,
    pub leases_expired: u64,
    pub backups_issued: u64,
    pub samples_merged: u64,
}

impl JobCounters {
    /// Add another job's counters (a farm's totals).
    pub fn add(&mut self, o: &JobCounters) {
        self.merged += o.merged;
        self.duplicates_dropped += o.duplicates_dropped;
        self.rejected += o.rejected;
        self.leases_expired += o.leases_expired;
        self.backups_issued += o.backups_issued;
        self.samples_merged += o.samples_merged;
    }
}

pub struct JobState {
    plan: Plan,
    film: Film,
    /// The next never-leased batch, as a dense index in hand-out order (the queue is lazy, so a
    /// job of millions of batches costs no memory for it).
    fresh: usize,
    /// Batches whose leases ended unfinished: handed out before fresh ones, in order.
    requeued: VecDeque<BatchId>,
    /// Outstanding batch → (workers holding it, its place in hand-out order when first leased).
    outstanding: HashMap<BatchId, (Vec<String>, u64)>,
    /// How many batches were ever handed out: the next batch's place in hand-out order.
    handed_out: u64,
    /// Batch → every worker that ever held it and has not yet delivered it.
    ever_held: HashMap<BatchId, Vec<String>>,
    /// One bit per batch (dense index): merged.
    merged: Vec<u64>,
    workers: HashMap<String, Worker>,
    /// Ids for workers that join this job alone (its unit tests; the farm gives real ids).
    #[cfg(test)]
    next_worker: u64,
    counters: JobCounters,
    stats: PathStats,
    /// What happened, for the caller to publish (joins, losses, expiries, rejections).
    events: Vec<Event>,
    /// Samples of the whole job (every pixel × spp), fixed by the plan.
    total_samples: u64,
    /// Samples already in the film when the job started.
    resumed_samples: u64,
    /// One batch's decoded sums, reused from submission to submission.
    scratch: Vec<PixelSum>,
}

impl JobState {
    /// A job over `width × height` pixels; `merged` lists batches already done (with their sums
    /// already in `film`), e.g. recovered from a journal.
    pub fn new(plan: Plan, film: Film, merged: &HashSet<BatchId>) -> JobState {
        let mut done = vec![0u64; plan.batch_count().div_ceil(64)];
        let mut counters = JobCounters {
            samples_merged: film.samples(),
            ..Default::default()
        };
        for b in merged.iter().filter(|b| plan.contains(**b)) {
            let i = plan.index(*b);
            done[i / 64] |= 1 << (i % 64);
            counters.merged += 1;
        }
        let plan_total = plan
            .tiles
            .iter()
            .map(|t| t.pixel_count() as u64)
            .sum::<u64>()
            * plan.spp as u64;
        JobState {
            plan,
            film,
            fresh: 0,
            requeued: VecDeque::new(),
            outstanding: HashMap::new(),
            handed_out: 0,
            ever_held: HashMap::new(),
            merged: done,
            workers: HashMap::new(),
            #[cfg(test)]
            next_worker: 1,
            counters,
            stats: PathStats::default(),
            events: Vec::new(),
            total_samples: plan_total,
            resumed_samples: counters.samples_merged,
            scratch: Vec::new(),
        }
    }

    pub fn plan(&self) -> &Plan {
        &self.plan
    }

    pub fn film(&self) -> &Film {
        &self.film
    }

    pub fn counters(&self) -> JobCounters {
        self.counters
    }

    pub fn stats(&self) -> PathStats {
        self.stats
    }

    fn is_merged(&self, b: BatchId) -> bool {
        let i = self.plan.index(b);
        self.merged[i / 64] & (1 << (i % 64)) != 0
    }

    fn set_merged(&mut self, b: BatchId) {
        let i = self.plan.index(b);
        self.merged[i / 64] |= 1 << (i % 64);
    }

    /// Every sample range the film covers, per batch (for a journal snapshot): merged batches
    /// whole, partial ones up to their first sample still to render.
    pub fn coverage(&self) -> Vec<crate::journal::Coverage> {
        let mut out = Vec::new();
        for i in 0..self.plan.batch_count() {
            let b = self.plan.batch_at(i);
            let nominal = self.plan.samples(b.pass);
            let end = if self.is_merged(b) {
                Some(nominal.end)
            } else {
                self.plan.partial.get(&b).copied()
            };
            if let Some(end) = end {
                out.push(crate::journal::Coverage {
                    batch: b,
                    begin: nominal.start,
                    end,
                });
            }
        }
        out
    }

    /// The next batch to hand out: unfinished ones whose lease ended first, then fresh ones.
    fn pop_next(&mut self) -> Option<BatchId> {
        while let Some(b) = self.requeued.pop_front() {
            if !self.is_merged(b) && !self.outstanding.contains_key(&b) {
                return Some(b);
            }
        }
        while self.fresh < self.plan.batch_count() {
            let b = self.plan.batch_at(self.fresh);
            self.fresh += 1;
            if !self.is_merged(b) && !self.outstanding.contains_key(&b) {
                return Some(b);
            }
        }
        None
    }

    pub fn is_complete(&self) -> bool {
        self.counters.merged as usize == self.plan.batch_count()
    }

    pub fn total_samples(&self) -> u64 {
        self.total_samples
    }

    pub fn take_events(&mut self) -> Vec<Event> {
        std::mem::take(&mut self.events)
    }

    /// The progress event of the moment.
    pub fn progress(&self) -> Event {
        Event::Progress {
            samples_done: self.counters.samples_merged,
            total: self.total_samples,
            resumed: self.resumed_samples,
            workers: self.workers.len(),
        }
    }

    /// A worker the farm knows already (by its id) starts taking work from this job. Nothing is
    /// published: the farm announces workers once, not once per job.
    pub fn admit(&mut self, id: &str, threads: u32, now: Instant) {
        self.workers
            .entry(id.to_string())
            .or_insert_with(|| Worker {
                last_seen: now,
                leased: HashSet::new(),
                samples_per_second: 0.0,
                threads: threads.max(1),
            });
    }

    /// Whether `worker` takes work from this job.
    pub fn has_worker(&self, worker: &str) -> bool {
        self.workers.contains_key(worker)
    }

    /// `worker` stops taking work from this job if it holds none of its batches (a job it was
    /// admitted to but got nothing from). Returns whether it was dropped.
    pub fn forget_if_idle(&mut self, worker: &str) -> bool {
        let idle = self
            .workers
            .get(worker)
            .is_some_and(|w| w.leased.is_empty())
            && !self
                .ever_held
                .values()
                .any(|h| h.iter().any(|x| x == worker));
        if idle {
            self.workers.remove(worker);
        }
        idle
    }

    /// Batches leased and not yet merged.
    pub fn outstanding_count(&self) -> usize {
        self.outstanding.len()
    }

    /// Workers holding at least one batch of this job.
    pub fn holders(&self) -> usize {
        self.workers
            .values()
            .filter(|w| !w.leased.is_empty())
            .count()
    }

    /// Batches `worker` holds a lease on.
    pub fn held_by(&self, worker: &str) -> usize {
        self.workers.get(worker).map_or(0, |w| w.leased.len())
    }

    fn touch(&mut self, worker: &str, now: Instant) -> Result<&mut Worker, RequestError> {
        let w = self
            .workers
            .get_mut(worker)
            .ok_or_else(|| RequestError::UnknownWorker(worker.to_string()))?;
        w.last_seen = now;
        Ok(w)
    }

    /// Extend the worker's leases.
    pub fn heartbeat(&mut self, worker: &str, now: Instant) -> Result<(), RequestError> {
        self.touch(worker, now).map(|_| ())
    }

    /// Hand `worker` about [`LEASE_TARGET`] of work at `samples_per_second` (its own measure;
    /// with none yet, 2 batches). With the queue empty, a worker with no more than its threads'
    /// worth of `in_hand` unfinished batches gets backups; a busier one gets nothing yet.
    #[cfg(test)]
    pub fn lease(
        &mut self,
        worker: &str,
        samples_per_second: f64,
        in_hand: u32,
        now: Instant,
    ) -> Result<LeaseOutcome, RequestError> {
        self.lease_with(worker, samples_per_second, in_hand, now, true)
    }

    /// [`JobState::lease`], with backups only if `backups` (a farm first looks for fresh work in
    /// every job before it hands out duplicates).
    pub fn lease_with(
        &mut self,
        worker: &str,
        samples_per_second: f64,
        in_hand: u32,
        now: Instant,
        backups: bool,
    ) -> Result<LeaseOutcome, RequestError> {
        let done = self.is_complete();
        let w = self.touch(worker, now)?;
        if done {
            return Ok(LeaseOutcome {
                batches: Vec::new(),
                job_done: true,
            });
        }
        if samples_per_second.is_finite() && samples_per_second > 0.0 {
            w.samples_per_second = samples_per_second;
        }
        let budget = w.samples_per_second * LEASE_TARGET.as_secs_f64();
        let about_to_idle = in_hand <= w.threads;
        let mut batches = Vec::new();
        let mut samples = 0.0;
        while batches.len() < MAX_LEASE_BATCHES && (batches.len() < 2 || samples < budget) {
            let Some(b) = self.pop_next() else {
                break;
            };
            samples += self.plan.batch_samples(b) as f64;
            batches.push(b);
        }
        if batches.is_empty() && about_to_idle && backups {
            batches = self.backups_for(worker, 2);
            self.counters.backups_issued += batches.len() as u64;
        }
        for b in &batches {
            let order = self.handed_out;
            let entry = self
                .outstanding
                .entry(*b)
                .or_insert_with(|| (Vec::new(), order));
            self.handed_out += 1;
            entry.0.push(worker.to_string());
            let held = self.ever_held.entry(*b).or_default();
            if !held.iter().any(|h| h == worker) {
                held.push(worker.to_string());
            }
        }
        let w = self.workers.get_mut(worker).expect("touched above");
        w.leased.extend(batches.iter().copied());
        Ok(LeaseOutcome {
            batches,
            job_done: false,
        })
    }

    /// Up to `n` outstanding batches `worker` does not hold, held by fewer than
    /// [`MAX_HOLDERS`] workers: duplicates for an idle worker at the end of the job.
    ///
    /// The most recently handed out come first. A worker renders its batches in the order it
    /// got them, so those are the ones its holder will reach last: the holder works forward
    /// through its list, the backup backward, and they meet in the middle with almost no batch
    /// rendered twice. A stuck holder's batches are all backed up in turn all the same.
    fn backups_for(&self, worker: &str, n: usize) -> Vec<BatchId> {
        let mut candidates: Vec<(u64, BatchId)> = self
            .outstanding
            .iter()
            .filter(|(_, (holders, _))| {
                holders.len() < MAX_HOLDERS && !holders.iter().any(|h| h == worker)
            })
            .map(|(b, (_, order))| (*order, *b))
            .collect();
        candidates.sort_unstable_by(|a, b| b.cmp(a));
        candidates.into_iter().take(n).map(|(_, b)| b).collect()
    }

    /// Merge a batch's sums. Validates everything before touching the film.
    pub fn submit(
        &mut self,
        worker: &str,
        batch: BatchId,
        sums: &[u8],
        stats: PathStats,
        now: Instant,
    ) -> Result<SubmitOutcome, RequestError> {
        self.touch(worker, now)?;
        if !self.plan.contains(batch) {
            self.counters.rejected += 1;
            return Err(RequestError::NoSuchBatch(batch));
        }
        if self.is_merged(batch) {
            self.counters.duplicates_dropped += 1;
            if let Some(w) = self.workers.get_mut(worker) {
                w.leased.remove(&batch);
            }
            return Ok(SubmitOutcome::Duplicate);
        }
        let held = self
            .ever_held
            .get(&batch)
            .is_some_and(|h| h.iter().any(|x| x == worker));
        if !held {
            self.counters.rejected += 1;
            return Err(RequestError::NotLeased(batch));
        }
        let tile = self.plan.tiles[batch.tile as usize];
        let count = self.plan.batch_range(batch).len() as u64;
        let mut decoded = std::mem::take(&mut self.scratch);
        let result = decode_sums_into(sums, tile.pixel_count(), count, &mut decoded);
        if let Err(e) = result {
            self.scratch = decoded;
            self.counters.rejected += 1;
            self.withdraw(worker, batch);
            return Err(RequestError::BadSums(batch, e));
        }
        self.film.add_tile(&tile, &decoded);
        self.scratch = decoded;
        self.set_merged(batch);
        self.counters.merged += 1;
        self.counters.samples_merged += self.plan.batch_samples(batch);
        self.stats.add(&stats);
        if let Some((holders, _)) = self.outstanding.remove(&batch) {
            for h in holders {
                if let Some(w) = self.workers.get_mut(&h) {
                    w.leased.remove(&batch);
                }
            }
        }
        self.ever_held.remove(&batch);
        Ok(SubmitOutcome::Merged)
    }

    /// `worker` delivered bad sums for `batch`: it no longer holds the batch, which goes back to
    /// the front of the queue unless another worker holds it, so a faulty worker cannot keep a
    /// batch from being done by heartbeating. Leasing it again is allowed.
    fn withdraw(&mut self, worker: &str, batch: BatchId) {
        if let Some(w) = self.workers.get_mut(worker) {
            w.leased.remove(&batch);
        }
        if let Some(held) = self.ever_held.get_mut(&batch) {
            held.retain(|h| h != worker);
            if held.is_empty() {
                self.ever_held.remove(&batch);
            }
        }
        if self.release(worker, &HashSet::from([batch])) > 0 {
            self.events.push(Event::BatchRequeued {
                tile: batch.tile,
                pass: batch.pass,
                worker: worker.to_string(),
            });
        }
    }

    /// The worker leaves this job (the farm announces it): its leases go back to the queue.
    /// Returns how many batches went back.
    pub fn leave_counting(&mut self, worker: &str) -> Result<usize, RequestError> {
        let w = self
            .workers
            .remove(worker)
            .ok_or_else(|| RequestError::UnknownWorker(worker.to_string()))?;
        Ok(self.release(worker, &w.leased))
    }

    /// The farm lost `worker`: its leases expire. Returns how many batches went back.
    pub fn expire_worker(&mut self, worker: &str) -> usize {
        let Some(w) = self.workers.remove(worker) else {
            return 0;
        };
        self.counters.leases_expired += w.leased.len() as u64;
        self.release(worker, &w.leased)
    }

    /// Drop `worker` from the holders of `batches`; those nobody holds go back to the front of
    /// the queue, in hand-out order. Returns how many went back.
    fn release(&mut self, worker: &str, batches: &HashSet<BatchId>) -> usize {
        let mut back: Vec<BatchId> = Vec::new();
        for b in batches {
            if let Some((holders, _)) = self.outstanding.get_mut(b) {
                holders.retain(|h| h != worker);
                if holders.is_empty() {
                    self.outstanding.remove(b);
                    if !self.is_merged(*b) {
                        back.push(*b);
                    }
                }
            }
        }
        back.sort_by_key(|b| self.plan.index(*b));
        for b in back.iter().rev() {
            self.requeued.push_front(*b);
        }
        back.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tessera_job::PixelSum;
    use tessera_job::sums::encode_sums;

    impl JobState {
        /// A worker joins this job alone (the farm gives ids in a coordinator): `#1`, `#2`, ….
        fn join(&mut self, threads: u32, now: Instant) -> Result<String, RequestError> {
            let id = format!("#{}", self.next_worker);
            self.next_worker += 1;
            self.admit(&id, threads, now);
            Ok(id)
        }
    }

    fn state() -> JobState {
        let plan = Plan::new(8, 4, 4, 4, 2); // 2 tiles × 2 passes
        JobState::new(plan, Film::new(8, 4, 4), &HashSet::new())
    }

    fn sums(state: &JobState, b: BatchId, value: f32) -> Vec<u8> {
        let n = state.plan().samples(b.pass).len();
        let mut p = PixelSum::default();
        for _ in 0..n {
            p.add_sample(glam::Vec3A::splat(value));
        }
        encode_sums(&vec![p; state.plan().tiles[b.tile as usize].pixel_count()])
    }

    #[test]
    fn batches_go_out_pass_major_and_merge_once() {
        let mut s = state();
        let t = Instant::now();
        let w = s.join(1, t).unwrap();
        let lease = s.lease(&w, 0.0, 0, t).unwrap();
        assert_eq!(
            lease.batches,
            vec![BatchId { tile: 0, pass: 0 }, BatchId { tile: 1, pass: 0 }]
        );
        let b = lease.batches[0];
        let bytes = sums(&s, b, 1.0);
        assert_eq!(
            s.submit(&w, b, &bytes, PathStats::default(), t),
            Ok(SubmitOutcome::Merged)
        );
        assert_eq!(
            s.submit(&w, b, &bytes, PathStats::default(), t),
            Ok(SubmitOutcome::Duplicate)
        );
        assert_eq!(s.counters().duplicates_dropped, 1);
        let film = s.film().clone();
        // Unleased batch, bad sums: rejected, film unchanged.
        let unleased = BatchId { tile: 0, pass: 1 };
        assert_eq!(
            s.submit(
                &w,
                unleased,
                &sums(&s, unleased, 1.0),
                PathStats::default(),
                t
            ),
            Err(RequestError::NotLeased(unleased))
        );
        let b1 = lease.batches[1];
        assert!(matches!(
            s.submit(&w, b1, &bytes[1..], PathStats::default(), t),
            Err(RequestError::BadSums(..))
        ));
        // A batch refused for bad sums goes back to the queue, first in line; its sender no
        // longer holds it.
        assert!(
            s.take_events()
                .iter()
                .any(|e| matches!(e, Event::BatchRequeued { tile, pass, .. } if BatchId { tile: *tile, pass: *pass } == b1))
        );
        assert_eq!(
            s.submit(&w, b1, &bytes, PathStats::default(), t),
            Err(RequestError::NotLeased(b1))
        );
        let other = s.join(1, t).unwrap();
        assert_eq!(s.lease(&other, 0.0, 0, t).unwrap().batches[0], b1);
        assert!(matches!(
            s.submit("nobody", b1, &bytes, PathStats::default(), t),
            Err(RequestError::UnknownWorker(_))
        ));
        assert_eq!(
            s.submit(
                &w,
                BatchId { tile: 9, pass: 0 },
                &bytes,
                PathStats::default(),
                t
            ),
            Err(RequestError::NoSuchBatch(BatchId { tile: 9, pass: 0 }))
        );
        assert_eq!(s.film(), &film);
    }

    #[test]
    fn a_silent_worker_loses_its_leases_to_the_front_of_the_queue() {
        let mut s = state();
        let t = Instant::now();
        let a = s.join(1, t).unwrap();
        let b = s.join(1, t).unwrap();
        let lease_a = s.lease(&a, 0.0, 0, t).unwrap();
        s.heartbeat(&b, t + WORKER_TIMEOUT).unwrap();
        // The farm finds it silent (farm.rs tests the timeout and the `WorkerLost` event).
        assert_eq!(s.expire_worker(&a), lease_a.batches.len());
        assert_eq!(s.counters().leases_expired, lease_a.batches.len() as u64);
        let lease_b = s.lease(&b, 0.0, 0, t + WORKER_TIMEOUT).unwrap();
        assert_eq!(
            lease_b.batches, lease_a.batches,
            "expired batches come first, in order"
        );
        // A late result from the lost worker is not merged (it no longer exists).
        let bytes = sums(&s, lease_a.batches[0], 1.0);
        assert!(
            s.submit(&a, lease_a.batches[0], &bytes, PathStats::default(), t)
                .is_err()
        );
    }

    #[test]
    fn an_idle_worker_gets_a_backup_and_the_first_result_wins() {
        let mut s = JobState::new(
            Plan::new(4, 4, 4, 2, 2),
            Film::new(4, 4, 4),
            &HashSet::new(),
        );
        let t = Instant::now();
        let slow = s.join(1, t).unwrap();
        let fast = s.join(1, t).unwrap();
        let only = s.lease(&slow, 0.0, 0, t).unwrap().batches;
        assert_eq!(only.len(), 1);
        let backup = s.lease(&fast, 0.0, 0, t).unwrap().batches;
        assert_eq!(backup, only);
        assert_eq!(s.counters().backups_issued, 1);
        let bytes = sums(&s, only[0], 2.0);
        assert_eq!(
            s.submit(&fast, only[0], &bytes, PathStats::default(), t),
            Ok(SubmitOutcome::Merged)
        );
        assert_eq!(
            s.submit(&slow, only[0], &bytes, PathStats::default(), t),
            Ok(SubmitOutcome::Duplicate)
        );
        assert!(s.is_complete());
        assert!(s.lease(&slow, 0.0, 0, t).unwrap().job_done);
    }

    /// 16 tiles of 1 pass, a slow worker holding them all in one lease, and an idle fast worker
    /// of `fast_threads` threads: (state, slow, fast, the slow one's batches), at `t`.
    fn slow_holds_all(fast_threads: u32, t: Instant) -> (JobState, String, String, Vec<BatchId>) {
        let mut s = JobState::new(
            Plan::new(16, 16, 4, 2, 2),
            Film::new(16, 16, 4),
            &HashSet::new(),
        );
        let slow = s.join(1, t).unwrap();
        let fast = s.join(fast_threads, t).unwrap();
        let held = s.lease(&slow, 1e9, 0, t).unwrap().batches;
        assert_eq!(held.len(), 16);
        (s, slow, fast, held)
    }

    #[test]
    fn backups_start_from_the_batches_their_holder_reaches_last() {
        let t = Instant::now();
        let (mut s, _, fast, held) = slow_holds_all(1, t);
        let first = s.lease(&fast, 0.0, 0, t).unwrap().batches;
        assert_eq!(first, vec![held[15], held[14]]);
        let next = s.lease(&fast, 0.0, 0, t).unwrap().batches;
        assert_eq!(next, vec![held[13], held[12]]);
        // A batch the fast worker delivers leaves the pool of candidates for good.
        let bytes = sums(&s, held[15], 1.0);
        s.submit(&fast, held[15], &bytes, PathStats::default(), t)
            .unwrap();
        let later = s.lease(&fast, 0.0, 0, t).unwrap().batches;
        assert_eq!(later, vec![held[11], held[10]]);
    }

    #[test]
    fn only_a_worker_about_to_run_out_gets_backups() {
        let t = Instant::now();
        let (mut s, _, fast, held) = slow_holds_all(2, t);
        // Three batches in hand on two threads: both threads have work after this one.
        let busy = s.lease(&fast, 0.0, 3, t).unwrap();
        assert!(busy.batches.is_empty() && !busy.job_done);
        assert_eq!(s.counters().backups_issued, 0);
        // Two in hand on two threads: a thread runs out after these.
        let backups = s.lease(&fast, 0.0, 2, t).unwrap().batches;
        assert_eq!(backups, vec![held[15], held[14]]);
        // A worker that joined saying 0 threads counts as one.
        let zero = s.join(0, t).unwrap();
        assert!(s.lease(&zero, 0.0, 2, t).unwrap().batches.is_empty());
        assert_eq!(s.lease(&zero, 0.0, 1, t).unwrap().batches.len(), 2);
    }

    #[test]
    fn progress_counts_merged_samples_and_workers() {
        let mut s = state();
        let t = Instant::now();
        let a = s.join(4, t).unwrap();
        s.join(2, t).unwrap();
        let lease = s.lease(&a, 5000.0, 0, t).unwrap();
        let first = lease.batches[0];
        let bytes = sums(&s, first, 1.0);
        s.submit(&a, first, &bytes, PathStats::default(), t)
            .unwrap();
        assert_eq!(s.counters().merged, 1);
        assert_eq!(
            s.progress(),
            Event::Progress {
                samples_done: s.plan().batch_samples(first),
                total: 8 * 4 * 4,
                resumed: 0,
                workers: 2
            }
        );
    }

    #[test]
    fn lease_size_follows_the_workers_throughput() {
        let mut s = JobState::new(
            Plan::new(64, 64, 4, 64, 1),
            Film::new(64, 64, 4),
            &HashSet::new(),
        );
        let t = Instant::now();
        let w = s.join(1, t).unwrap();
        // 16 samples a batch; 1,600 samples/s × 1.5 s = 2,400 samples = 150 batches.
        assert_eq!(s.lease(&w, 1600.0, 0, t).unwrap().batches.len(), 150);
    }
}
