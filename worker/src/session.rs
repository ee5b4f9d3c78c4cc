//! One session with a coordinator: lease batches, render them on the thread pool while
//! heartbeating from the async side, submit their sums (several to a call, without waiting for
//! each acknowledgement), until the job is done, the worker is interrupted or the connection is
//! lost.

use std::collections::HashMap;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::Arc;
use std::time::{Duration, Instant};

use tessera_job::sums::encode_sums;
use tessera_job::{PathStats, WorkItem};
use tessera_proto::{
    BatchSums, HeartbeatRequest, LeaseRequest, LeaveRequest, MAX_BATCHES_PER_SUBMIT,
    SUBMIT_BYTES_TARGET, SubmitRequest,
};
use tessera_render::render::render_tile;
use tokio::sync::{mpsc, watch};
use tonic::Code;

use crate::client::Client;
use crate::events::{Event, Events};
use crate::scenes::{JobContext, LoadError, Loader};
use crate::summary::Totals;

/// How often a rendering worker tells the coordinator it is alive.
pub const HEARTBEAT: Duration = Duration::from_secs(1);
/// Submissions awaiting their acknowledgement at once, at most: the coordinator's limit of
/// concurrent requests a connection. The coordinator acknowledges a result once its journal
/// holds it durably, and groups those syncs (up to 0.1 s apart), so a fast worker needs many.
const MAX_SUBMITS_IN_FLIGHT: usize = 64;
/// Work kept in hand beyond what is rendering, at the measured throughput, on top of two round
/// trips to the coordinator (see [`RoundTrip::ahead`]).
const AHEAD: Duration = Duration::from_millis(500);
/// The most work kept in hand for a slow link, whatever its round trip.
const MOST_AHEAD: Duration = Duration::from_secs(20);
/// How long a finished batch may wait for others to share its submission (one call for a few
/// batches spares the per-call costs on both sides). Nothing waits once nothing is rendering.
const SUBMIT_DELAY: Duration = Duration::from_millis(100);

/// How a session with one coordinator ended.
pub(crate) enum SessionEnd {
    Done,
    Interrupted,
    /// The connection or the coordinator's memory of us was lost: join again.
    Lost(Lost),
}

/// Why a session was lost.
#[derive(Debug, thiserror::Error)]
pub(crate) enum Lost {
    /// A call to the coordinator failed: the status says why (the coordinator's words).
    #[error("{}", status.message())]
    Call { call: Call, status: tonic::Status },
    /// A task of the session (a call or a load off the loop) panicked or was cancelled.
    #[error("a {what} task failed: {error}")]
    Task {
        what: &'static str,
        error: tokio::task::JoinError,
    },
    /// A job's scene could not be loaded (its batches are given back).
    #[error(transparent)]
    Scene(LoadError),
}

/// The session's calls to the coordinator, for [`Lost::Call`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Call {
    Lease,
    Submit,
    Heartbeat,
}

/// A leased batch outside its job's film or sample count (or malformed): the coordinator's
/// mistake; the batch is skipped.
#[derive(Debug, thiserror::Error)]
#[error("the coordinator sent an impossible batch {batch:?}")]
pub(crate) struct ImpossibleBatch {
    batch: tessera_proto::Batch,
}

struct BatchResult {
    job_id: String,
    work: WorkItem,
    sums: Result<(Vec<u8>, PathStats), String>,
    samples: u64,
    seconds: f64,
}

/// An exponential moving average's next value (a fifth of the way to `new`), or `new` itself
/// when there is nothing yet (`old` is 0).
fn smooth(old: f64, new: f64) -> f64 {
    if old == 0.0 {
        new
    } else {
        0.8 * old + 0.2 * new
    }
}

/// How long `call` took, and what it gave.
async fn timed<T>(call: impl std::future::Future<Output = T>) -> (Duration, T) {
    let start = Instant::now();
    let out = call.await;
    (start.elapsed(), out)
}

/// Samples per second of the whole worker: an average of its batches' single-thread rates
/// times the thread count.
struct Throughput {
    per_thread: f64,
    threads: usize,
}

impl Throughput {
    fn record(&mut self, samples: u64, seconds: f64) {
        if seconds <= 0.0 {
            return;
        }
        self.per_thread = smooth(self.per_thread, samples as f64 / seconds);
    }

    fn rate(&self) -> f64 {
        self.per_thread * self.threads as f64
    }
}

/// The round trip to the coordinator (a lease or heartbeat call, start to reply), smoothed:
/// on a slow link the worker asks for its next work that much earlier, so that its threads do
/// not wait for the network.
#[derive(Default)]
struct RoundTrip {
    secs: f64,
}

impl RoundTrip {
    fn record(&mut self, took: Duration) {
        self.secs = smooth(self.secs, took.as_secs_f64());
    }

    /// How far ahead of the render threads to keep work: [`AHEAD`] plus two round trips (the
    /// lease that asks for it, and one lost or slowed on the way), at most [`MOST_AHEAD`].
    fn ahead(&self) -> Duration {
        (AHEAD + Duration::from_secs_f64(2.0 * self.secs)).min(MOST_AHEAD)
    }
}

pub(crate) struct Session {
    pub(crate) client: Client,
    pub(crate) worker_id: String,
    /// What each job's batches render with, by job id, and when it was last used.
    pub(crate) jobs: HashMap<String, (Arc<JobContext>, Instant)>,
    pub(crate) loader: Loader,
    pub(crate) pool: Arc<rayon::ThreadPool>,
    pub(crate) threads: usize,
    pub(crate) events: Events,
}

/// How long a job's context is kept unused (its scene with it) once another job loads.
const KEEP_UNUSED_JOB: Duration = Duration::from_secs(60);

/// The work a leased batch asks for, if it fits its job's film and sample count.
fn check_batch(job: &JobContext, b: &tessera_proto::Batch) -> Result<WorkItem, ImpossibleBatch> {
    let impossible = || ImpossibleBatch { batch: b.clone() };
    let work = WorkItem::try_from(b).map_err(|_| impossible())?;
    let t = work.tile;
    let fits =
        t.x.checked_add(t.width)
            .is_some_and(|r| r <= job.scene.width)
            && t.y
                .checked_add(t.height)
                .is_some_and(|r| r <= job.scene.height)
            && work.samples.end <= job.settings.spp;
    if fits { Ok(work) } else { Err(impossible()) }
}

impl Session {
    fn spawn(
        &self,
        job_id: &str,
        job: &Arc<JobContext>,
        work: WorkItem,
        tx: &mpsc::UnboundedSender<BatchResult>,
    ) {
        let (job, job_id, tx) = (job.clone(), job_id.to_string(), tx.clone());
        self.pool.spawn(move || {
            let start = Instant::now();
            let samples = work.sample_count();
            let sums = catch_unwind(AssertUnwindSafe(|| {
                let mut stats = PathStats::default();
                let sums = render_tile(
                    &job.scene,
                    &job.lights,
                    &job.settings,
                    &work.tile,
                    work.samples.clone(),
                    &mut stats,
                );
                (encode_sums(&sums), stats)
            }))
            .map_err(|p| {
                p.downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| p.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "panic".into())
            });
            let _ = tx.send(BatchResult {
                job_id,
                work,
                sums,
                samples,
                seconds: start.elapsed().as_secs_f64(),
            });
        });
    }

    /// Render `batch` if its job is loaded (returns its samples), else keep it for when it is.
    fn start_batch(
        &mut self,
        batch: tessera_proto::Batch,
        waiting: &mut HashMap<String, Vec<tessera_proto::Batch>>,
        tx: &mpsc::UnboundedSender<BatchResult>,
    ) -> Option<u64> {
        let Some((job, used)) = self.jobs.get_mut(&batch.job_id) else {
            waiting.entry(batch.job_id.clone()).or_default().push(batch);
            return None;
        };
        *used = Instant::now();
        let job = job.clone();
        match check_batch(&job, &batch) {
            Ok(work) => {
                let samples = work.sample_count();
                self.spawn(&batch.job_id, &job, work, tx);
                Some(samples)
            }
            Err(e) => {
                (self.events)(Event::BadBatch {
                    message: e.to_string(),
                });
                None
            }
        }
    }

    async fn leave(&mut self, reason: &str) {
        let _ = self
            .client
            .leave(LeaveRequest {
                worker_id: self.worker_id.clone(),
                reason: reason.to_string(),
            })
            .await;
    }

    pub(crate) async fn run(
        mut self,
        interrupts: &mut watch::Receiver<u32>,
        totals: &mut Totals,
    ) -> SessionEnd {
        let (tx, mut rx) = mpsc::unbounded_channel::<BatchResult>();
        let mut in_flight: usize = 0;
        let mut in_flight_samples: u64 = 0;
        let mut throughput = Throughput {
            per_thread: 0.0,
            threads: self.threads,
        };
        let mut finishing = false;
        let mut next_lease = Instant::now();
        let mut submits: tokio::task::JoinSet<(String, Result<bool, tonic::Status>)> =
            tokio::task::JoinSet::new();
        // Finished batches not yet sent, and when the first of them finished.
        let mut pending: Vec<BatchSums> = Vec::new();
        let mut pending_since = Instant::now();
        let mut heartbeat = tokio::time::interval(HEARTBEAT);
        heartbeat.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        let mut round_trip = RoundTrip::default();
        // The heartbeat in flight (one at a time, off the loop: a slow link must not stall it).
        let mut beats: tokio::task::JoinSet<(Duration, Result<bool, tonic::Status>)> =
            tokio::task::JoinSet::new();
        let mut leasing: tokio::task::JoinSet<(
            Duration,
            Result<tessera_proto::LeaseReply, tonic::Status>,
        )> = tokio::task::JoinSet::new();
        // Jobs whose scene is on its way, and the batches leased for them meanwhile (counted in
        // hand: their leases are ours, kept alive by the heartbeats).
        let mut loading: tokio::task::JoinSet<(String, Result<Arc<JobContext>, LoadError>)> =
            tokio::task::JoinSet::new();
        let mut waiting: HashMap<String, Vec<tessera_proto::Batch>> = HashMap::new();
        let mut beat_at = (Instant::now(), totals.render_seconds);
        loop {
            // Keep work in hand beyond what is rendering: enough to cover the round trip.
            let want_more = if throughput.rate() > 0.0 {
                (in_flight_samples as f64) < throughput.rate() * round_trip.ahead().as_secs_f64()
            } else {
                in_flight < self.threads
            };
            // Lease off the loop too (one call at a time): on a slow link, results must keep
            // flowing out while the next work is on its way in.
            if !finishing && want_more && leasing.is_empty() && Instant::now() >= next_lease {
                let request = LeaseRequest {
                    worker_id: self.worker_id.clone(),
                    samples_per_second: throughput.rate(),
                    batches_in_hand: in_flight as u32,
                };
                let mut client = self.client.clone();
                leasing.spawn(async move {
                    let (took, reply) = timed(client.lease(request)).await;
                    (took, reply.map(|r| r.into_inner()))
                });
            }
            let send_now = !pending.is_empty()
                && (in_flight == 0
                    || pending.len() >= MAX_BATCHES_PER_SUBMIT
                    || pending.iter().map(|b| b.sums.len()).sum::<usize>() >= SUBMIT_BYTES_TARGET
                    || pending_since.elapsed() >= SUBMIT_DELAY);
            if send_now && submits.len() < MAX_SUBMITS_IN_FLIGHT {
                let batches = std::mem::take(&mut pending);
                let what = describe(&batches);
                let request = SubmitRequest {
                    worker_id: self.worker_id.clone(),
                    batches,
                };
                // Submit without waiting: the coordinator acknowledges only once the batches
                // are durable, and rendering and leasing must not wait for its disk.
                let mut client = self.client.clone();
                submits.spawn(async move {
                    (
                        what,
                        client.submit(request).await.map(|r| r.get_ref().job_done),
                    )
                });
            }
            if finishing && in_flight == 0 && submits.is_empty() && pending.is_empty() {
                self.leave("interrupted; finished the batches in hand")
                    .await;
                return SessionEnd::Interrupted;
            }
            let wait_for_lease = tokio::time::sleep_until(next_lease.into());
            tokio::select! {
                Some(result) = rx.recv() => {
                    in_flight -= 1;
                    in_flight_samples -= result.samples;
                    // About to idle, the coordinator may have backups for us now: an empty
                    // reply's wait ends when a thread runs out of work.
                    if in_flight <= self.threads {
                        next_lease = next_lease.min(Instant::now());
                    }
                    let (sums, stats) = match result.sums {
                        Ok(x) => x,
                        Err(panic) => {
                            (self.events)(Event::Panicked { tile: result.work.id.tile, pass: result.work.id.pass, message: panic });
                            self.leave("a render panicked").await;
                            return SessionEnd::Interrupted;
                        }
                    };
                    throughput.record(result.samples, result.seconds);
                    totals.batches += 1;
                    totals.samples += result.samples;
                    totals.render_seconds += result.seconds;
                    if pending.is_empty() {
                        pending_since = Instant::now();
                    }
                    pending.push(BatchSums {
                        job_id: result.job_id,
                        tile: result.work.id.tile,
                        pass: result.work.id.pass,
                        sums,
                        stats: Some((&stats).into()),
                    });
                }
                Some(joined) = submits.join_next(), if !submits.is_empty() => {
                    match joined {
                        Ok((_, Ok(true))) => return SessionEnd::Done,
                        Ok((_, Ok(false))) => {}
                        Ok((what, Err(s))) if s.code() == Code::InvalidArgument => {
                            (self.events)(Event::SubmissionRejected { what, message: s.message().to_string() });
                        }
                        Ok((_, Err(status))) => return SessionEnd::Lost(Lost::Call { call: Call::Submit, status }),
                        Err(error) => return SessionEnd::Lost(Lost::Task { what: "submission", error }),
                    }
                }
                _ = tokio::time::sleep_until((pending_since + SUBMIT_DELAY).into()), if !pending.is_empty() && submits.len() < MAX_SUBMITS_IN_FLIGHT => {}
                _ = heartbeat.tick() => {
                    if beats.is_empty() {
                        let mut client = self.client.clone();
                        // The render threads' share of time spent rendering since the last beat.
                        let (at, rendered) = beat_at;
                        let wall = at.elapsed().as_secs_f64() * self.threads as f64;
                        let busy = if wall > 0.0 { (totals.render_seconds - rendered) / wall } else { 0.0 };
                        beat_at = (Instant::now(), totals.render_seconds);
                        let request = HeartbeatRequest { worker_id: self.worker_id.clone(), busy };
                        beats.spawn(async move {
                            let (took, reply) = timed(client.heartbeat(request)).await;
                            (took, reply.map(|r| r.get_ref().job_done))
                        });
                    }
                }
                Some(leased) = leasing.join_next(), if !leasing.is_empty() => {
                    let reply = match leased {
                        Ok((took, Ok(reply))) => {
                            round_trip.record(took);
                            reply
                        }
                        Ok((_, Err(status))) => return SessionEnd::Lost(Lost::Call { call: Call::Lease, status }),
                        Err(error) => return SessionEnd::Lost(Lost::Task { what: "lease", error }),
                    };
                    if reply.job_done {
                        return SessionEnd::Done;
                    }
                    if reply.batches.is_empty() {
                        next_lease = Instant::now()
                            + Duration::from_millis(reply.retry_after_ms.max(10) as u64);
                    }
                    // Interrupted meanwhile: these are not rendered (leaving gives them back).
                    let batches = if finishing { Vec::new() } else { reply.batches };
                    for b in batches {
                        let job_id = b.job_id.clone();
                        let fresh = !self.jobs.contains_key(&job_id) && !waiting.contains_key(&job_id);
                        let samples = b.sample_end.saturating_sub(b.sample_begin) as u64
                            * b.width as u64 * b.height as u64;
                        if let Some(s) = self.start_batch(b, &mut waiting, &tx) {
                            in_flight += 1;
                            in_flight_samples += s;
                        } else if waiting.contains_key(&job_id) {
                            in_flight += 1;
                            in_flight_samples += samples;
                            if fresh {
                                let loader = self.loader.clone();
                                let (client, worker) = (self.client.clone(), self.worker_id.clone());
                                loading.spawn(async move {
                                    let loaded = loader.load(client, worker, job_id.clone()).await;
                                    (job_id, loaded)
                                });
                            }
                        }
                    }
                }
                Some(loaded) = loading.join_next(), if !loading.is_empty() => {
                    let (job_id, loaded) = match loaded {
                        Ok(x) => x,
                        Err(error) => return SessionEnd::Lost(Lost::Task { what: "scene", error }),
                    };
                    let held = waiting.remove(&job_id).unwrap_or_default();
                    for b in &held {
                        in_flight -= 1;
                        in_flight_samples -= b.sample_end.saturating_sub(b.sample_begin) as u64
                            * b.width as u64 * b.height as u64;
                    }
                    match loaded {
                        Ok(job) => {
                            // Jobs unused for a while go (and their scenes with them, once no
                            // job holds them).
                            self.jobs.retain(|_, (_, used)| used.elapsed() < KEEP_UNUSED_JOB);
                            self.jobs.insert(job_id, (job, Instant::now()));
                            for b in held {
                                if let Some(s) = self.start_batch(b, &mut waiting, &tx) {
                                    in_flight += 1;
                                    in_flight_samples += s;
                                }
                            }
                        }
                        Err(e) => {
                            // Its batches cannot be rendered here: leaving gives them back, and
                            // the worker joins again after a pause.
                            (self.events)(Event::SceneFailed { error: e.to_string() });
                            self.leave("cannot load a job's scene").await;
                            return SessionEnd::Lost(Lost::Scene(e));
                        }
                    }
                }
                Some(beat) = beats.join_next(), if !beats.is_empty() => {
                    match beat {
                        Ok((took, Ok(done))) => {
                            round_trip.record(took);
                            if done {
                                return SessionEnd::Done;
                            }
                        }
                        Ok((_, Err(status))) => return SessionEnd::Lost(Lost::Call { call: Call::Heartbeat, status }),
                        Err(error) => return SessionEnd::Lost(Lost::Task { what: "heartbeat", error }),
                    }
                }
                changed = interrupts.changed() => {
                    let count = if changed.is_ok() { *interrupts.borrow() } else { 2 };
                    if count >= 2 || in_flight == 0 {
                        (self.events)(Event::Interrupted { in_hand: in_flight, abandoning: true });
                        self.leave("interrupted; abandoned the batches in hand").await;
                        return SessionEnd::Interrupted;
                    }
                    (self.events)(Event::Interrupted { in_hand: in_flight, abandoning: false });
                    finishing = true;
                }
                _ = wait_for_lease, if !finishing && Instant::now() < next_lease => {}
            }
        }
    }
}

/// "tile 3 pass 1" or "4 batches (tile 3 pass 1, …)", for the log.
fn describe(batches: &[BatchSums]) -> String {
    match batches {
        [b] => format!("tile {} pass {}", b.tile, b.pass),
        [b, ..] => format!(
            "a submission of {} batches (tile {} pass {}, …)",
            batches.len(),
            b.tile,
            b.pass
        ),
        [] => "an empty submission".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn work_in_hand_covers_the_round_trip() {
        let mut rtt = RoundTrip::default();
        assert_eq!(rtt.ahead(), AHEAD);
        rtt.record(Duration::from_millis(500));
        assert_eq!(rtt.ahead(), AHEAD + Duration::from_secs(1));
        // Smoothed: one fast reply does not undo a slow link.
        rtt.record(Duration::from_millis(0));
        assert_eq!(rtt.ahead(), AHEAD + Duration::from_millis(800));
        rtt.record(Duration::from_secs(60));
        assert_eq!(rtt.ahead(), MOST_AHEAD);
    }
}
