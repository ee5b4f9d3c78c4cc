//! What happens in a coordinator, as data. The job state and the service publish typed
//! [`Event`]s; the command line turns them into log lines (human or JSON) and its progress
//! bar, and tests read their fields. Nothing downstream parses a sentence meant for a person.

use std::fmt;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;

use tessera_job::BatchId;

/// Where a coordinator's events go.
pub type Events = Arc<dyn Fn(Event) + Send + Sync>;

/// An events sink that drops everything.
pub fn discard() -> Events {
    Arc::new(|_| {})
}

/// How much an event matters to an operator.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Severity {
    /// Routine: progress, workers coming and going.
    Info,
    /// Something went wrong outside the coordinator (a lost worker, a refused request) or was
    /// repaired; the job goes on.
    Warning,
}

#[derive(Clone, Debug, PartialEq)]
pub enum Event {
    /// The service accepts workers at `address`.
    Listening { address: SocketAddr, job_id: String },
    /// The journal held work from an earlier run.
    Resumed {
        state_dir: PathBuf,
        batches: usize,
        records: usize,
    },
    /// The journal's torn final record was discarded (its batches will be rendered again).
    JournalRepaired { state_dir: PathBuf, message: String },
    WorkerJoined {
        worker: String,
        name: String,
        address: String,
        threads: u32,
    },
    WorkerLeft {
        worker: String,
        name: String,
        reason: String,
        /// Batches it held that went back to the queue.
        requeued: usize,
    },
    /// A worker was silent for too long: its leases expired.
    WorkerLost {
        worker: String,
        name: String,
        address: String,
        silent_secs: f64,
        leases_expired: usize,
        requeued: usize,
    },
    /// A batch went back to the front of the queue after `worker` sent bad sums for it.
    BatchRequeued { batch: BatchId, worker: String },
    /// A request was refused (bad token, bad batch, unknown bundle); nothing was merged.
    RequestRejected { address: String, reason: String },
    /// A connection was dropped before any call (the wrong protocol, an untrusted certificate).
    ConnectionDropped { address: String, reason: String },
    /// A worker was refused at its first call (another protocol or estimator version).
    WorkerRefused { address: String, reason: String },
    /// A long-lived coordinator accepts workers and submissions at `address`, with `jobs`
    /// jobs in its queue already.
    ServiceListening {
        address: SocketAddr,
        state_dir: PathBuf,
        jobs: usize,
    },
    /// The dashboard serves at `url`.
    DashboardListening { url: String, address: SocketAddr },
    /// A job joined the queue.
    JobQueued {
        job_id: String,
        name: String,
        priority: i32,
    },
    /// An operator paused, resumed, cancelled or reprioritised a job (`change`: what it is now).
    JobChanged {
        job_id: String,
        name: String,
        change: String,
    },
    /// A queued job is complete: its image is final.
    JobDone {
        job_id: String,
        name: String,
        samples: u64,
        /// Since the service started.
        seconds: f64,
        image: PathBuf,
    },
    /// A long-lived coordinator's running job, every few seconds: samples merged, of `total`,
    /// at `samples_per_second` over the last seconds (this run's samples only).
    JobProgress {
        job_id: String,
        name: String,
        samples_done: u64,
        total: u64,
        samples_per_second: f64,
        /// `None` while unknown.
        eta_seconds: Option<f64>,
        workers: u32,
    },
    /// Samples merged so far, of `total`; `resumed` of them came from the journal at start.
    Progress {
        samples_done: u64,
        total: u64,
        resumed: u64,
        workers: usize,
    },
}

impl Event {
    /// The event's name in machine-readable logs: `worker.joined`, `progress`, ….
    pub fn kind(&self) -> &'static str {
        match self {
            Event::Listening { .. } => "listening",
            Event::Resumed { .. } => "resumed",
            Event::JournalRepaired { .. } => "journal.repaired",
            Event::WorkerJoined { .. } => "worker.joined",
            Event::WorkerLeft { .. } => "worker.left",
            Event::WorkerLost { .. } => "worker.lost",
            Event::BatchRequeued { .. } => "batch.requeued",
            Event::RequestRejected { .. } => "request.rejected",
            Event::ConnectionDropped { .. } => "connection.dropped",
            Event::WorkerRefused { .. } => "worker.refused",
            Event::ServiceListening { .. } => "service.listening",
            Event::DashboardListening { .. } => "dashboard.listening",
            Event::JobQueued { .. } => "job.queued",
            Event::JobChanged { .. } => "job.changed",
            Event::JobDone { .. } => "job.done",
            Event::JobProgress { .. } => "job.progress",
            Event::Progress { .. } => "progress",
        }
    }

    pub fn severity(&self) -> Severity {
        match self {
            Event::JournalRepaired { .. }
            | Event::WorkerLost { .. }
            | Event::BatchRequeued { .. }
            | Event::RequestRejected { .. }
            | Event::ConnectionDropped { .. }
            | Event::WorkerRefused { .. } => Severity::Warning,
            _ => Severity::Info,
        }
    }
}

/// The event in words, for a person.
impl fmt::Display for Event {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Event::Listening { address, job_id } => {
                write!(f, "coordinator listening on {address} (job {job_id})")
            }
            Event::Resumed {
                state_dir,
                batches,
                records,
            } => write!(
                f,
                "resuming from {}: {batches} batches already merged ({records} records)",
                state_dir.display()
            ),
            Event::JournalRepaired { state_dir, message } => {
                write!(f, "journal {}: {message}", state_dir.display())
            }
            Event::WorkerJoined {
                worker,
                name,
                address,
                threads,
            } => write!(
                f,
                "worker {name} ({worker}, {address}, {threads} threads) joined"
            ),
            Event::WorkerLeft {
                worker,
                name,
                reason,
                requeued,
            } => {
                let reason = if reason.is_empty() {
                    "no reason given"
                } else {
                    reason
                };
                write!(f, "worker {name} ({worker}) left ({reason})")?;
                if *requeued > 0 {
                    write!(f, "; {requeued} batches back in the queue")?;
                }
                Ok(())
            }
            Event::WorkerLost {
                worker,
                name,
                address,
                silent_secs,
                leases_expired,
                requeued,
            } => write!(
                f,
                "worker {name} ({worker}, {address}) lost: silent for {silent_secs:.1} s; {leases_expired} leases expired, {requeued} batches back in the queue"
            ),
            Event::BatchRequeued { batch, worker } => write!(
                f,
                "batch (tile {}, pass {}) is back in the queue after {worker}'s bad result",
                batch.tile, batch.pass
            ),
            Event::RequestRejected { address, reason } => {
                write!(f, "rejected a request from {address}: {reason}")
            }
            Event::ConnectionDropped { address, reason } => {
                write!(f, "dropped a connection from {address}: {reason}")
            }
            Event::WorkerRefused { address, reason } => {
                write!(f, "refused a worker at {address}: {reason}")
            }
            Event::ServiceListening {
                address,
                state_dir,
                jobs,
            } => write!(
                f,
                "coordinator listening on {address}: a queue of jobs kept in {} ({jobs} jobs in it); submit with tessera submit SCENE --coordinator URL",
                state_dir.display()
            ),
            Event::DashboardListening { url, .. } => write!(f, "dashboard at {url}"),
            Event::JobQueued {
                job_id,
                name,
                priority,
            } => write!(
                f,
                "job {} ({name}) queued at priority {priority}",
                tessera_job::identity::short_id(job_id)
            ),
            Event::JobChanged {
                job_id,
                name,
                change,
            } => write!(
                f,
                "job {} ({name}) is {change}",
                tessera_job::identity::short_id(job_id)
            ),
            Event::JobDone {
                job_id,
                name,
                samples,
                image,
                ..
            } => write!(
                f,
                "job {} ({name}) done: {samples} samples in {}",
                tessera_job::identity::short_id(job_id),
                image.display()
            ),
            Event::JobProgress {
                job_id,
                name,
                samples_done,
                total,
                samples_per_second,
                eta_seconds,
                workers,
            } => {
                write!(
                    f,
                    "job {} ({name}): {:.1} % ({samples_done} of {total} samples), {:.2} Msamples/s, {workers} worker{}",
                    tessera_job::identity::short_id(job_id),
                    100.0 * *samples_done as f64 / (*total).max(1) as f64,
                    samples_per_second / 1e6,
                    if *workers == 1 { "" } else { "s" }
                )?;
                match eta_seconds {
                    Some(s) => write!(f, ", {:.0} s to go", s),
                    None => Ok(()),
                }
            }
            Event::Progress {
                samples_done,
                total,
                workers,
                ..
            } => write!(
                f,
                "{:.1} % ({samples_done} of {total} samples), {workers} worker{}",
                100.0 * *samples_done as f64 / (*total).max(1) as f64,
                if *workers == 1 { "" } else { "s" }
            ),
        }
    }
}
