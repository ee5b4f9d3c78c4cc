//! The long-lived coordinator's run: reopen the queue kept in the state folder, serve workers
//! and the queue over gRPC and the dashboard over HTTP, retire jobs as they complete, compact
//! journals, until shut down.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use tokio::net::TcpListener;

use crate::events::{Event, Events};
use crate::farm::{Farm, FarmJob, JobRecord, Phase};
use crate::open::CoordinatorError;
use crate::queue::{QUEUE_FILE, Queue, ServiceConfig};
use crate::{control, dashboard, grpc, output};
use tessera_job::identity::short_id as short;

/// How often a progress line is logged for each job that moved.
const PROGRESS_EVERY: Duration = Duration::from_secs(10);

/// A progress event for each live job whose samples moved since the last (`reported`).
fn progress(
    farm: &Mutex<Farm>,
    reported: &mut std::collections::HashMap<String, u64>,
) -> Vec<Event> {
    let farm = farm.lock().expect("farm lock");
    let mut out = Vec::new();
    for j in farm.jobs() {
        let Some(live) = &j.live else { continue };
        let done = live.state.counters().samples_merged;
        if reported.insert(j.record.id.clone(), done) == Some(done) {
            continue;
        }
        out.push(Event::JobProgress {
            job_id: j.record.id.clone(),
            name: j.record.name.clone(),
            samples_done: done,
            total: live.state.total_samples(),
            samples_per_second: live.samples_per_second(),
            eta_seconds: j.eta_seconds(),
            workers: live.state.holders() as u32,
        });
    }
    out
}

/// Reopen the queue kept in the state folder: every live job from its submission and journal.
fn reopen(queue: &Queue) -> Result<(), CoordinatorError> {
    let path = queue.dir.join(QUEUE_FILE);
    let records: Vec<JobRecord> = match std::fs::read(&path) {
        Ok(bytes) => serde_json::from_slice(&bytes).map_err(|e| {
            CoordinatorError::Config(format!("{}: not a tessera queue ({e})", path.display()))
        })?,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
        Err(e) => return Err(e.into()),
    };
    for record in records {
        let job = match record.phase {
            Phase::Done | Phase::Cancelled => FarmJob { record, live: None },
            Phase::Active | Phase::Paused => {
                let id = record.id.clone();
                let seq = record.seq;
                let request = queue.read_request(&id).map_err(CoordinatorError::Config)?;
                queue
                    .check(&request)
                    .and_then(|c| queue.open(c, &request, Some(record), seq))
                    .map_err(|e| CoordinatorError::Config(format!("job {}: {e}", short(&id))))?
            }
        };
        queue.farm.lock().expect("farm lock").add(job);
    }
    Ok(())
}

/// Serve the queue until `shutdown` resolves: workers on `listener`, the dashboard on `http`.
pub async fn serve_queue(
    listener: TcpListener,
    http: Option<TcpListener>,
    config: ServiceConfig,
    events: Events,
    shutdown: impl std::future::Future<Output = ()>,
) -> Result<(), CoordinatorError> {
    std::fs::create_dir_all(&config.state_dir)?;
    let _lock = output::lock(&config.state_dir.join("queue")).map_err(|_| {
        CoordinatorError::Config(format!(
            "another tessera coordinator serves {} (its queue.lock is held)",
            config.state_dir.display()
        ))
    })?;
    let farm = Arc::new(Mutex::new(Farm::new(false)));
    let queue = Arc::new(Queue::new(farm.clone(), &config, events.clone()));

    {
        let q = queue.clone();
        tokio::task::spawn_blocking(move || reopen(&q))
            .await
            .map_err(|e| std::io::Error::other(e.to_string()))??;
    }
    let failure = Arc::new(Mutex::new(None::<String>));
    let address = listener.local_addr()?;
    let serving = grpc::serve(
        listener,
        grpc::Services {
            farm: farm.clone(),
            queue: Some(control::QueueService {
                queue: queue.clone(),
            }),
            events: events.clone(),
            merged: queue.changed.clone(),
            failure: failure.clone(),
        },
        &grpc::Limits {
            max_tile: 1024,
            chunk_bytes: config.chunk_bytes,
        },
        config.token.as_deref(),
        config.tls.as_ref(),
    )?;
    let jobs = farm.lock().expect("farm lock").jobs().len();
    events(Event::ServiceListening {
        address,
        state_dir: config.state_dir.clone(),
        jobs,
    });
    let dashboard = match http {
        Some(l) => Some(dashboard::serve(l, queue.clone(), config.tls.as_ref())?),
        None => None,
    };
    tokio::pin!(shutdown);
    let mut tick = tokio::time::interval(Duration::from_millis(250));
    let mut next_compaction = Instant::now() + config.checkpoint;
    let mut next_progress = Instant::now() + PROGRESS_EVERY;
    let mut reported: std::collections::HashMap<String, u64> = Default::default();
    let outcome: Result<(), CoordinatorError> = loop {
        if let Some(e) = failure.lock().expect("failure lock").clone() {
            break Err(CoordinatorError::Persistence(e));
        }
        if let Err(e) = queue.retire_completed().await {
            break Err(CoordinatorError::Persistence(e));
        }
        tokio::select! {
            _ = queue.changed.notified() => {}
            _ = tick.tick() => {
                let happened = {
                    let mut f = farm.lock().expect("farm lock");
                    f.tick(Instant::now());
                    f.take_events()
                };
                happened.into_iter().for_each(|e| events(e));
                if Instant::now() >= next_progress {
                    next_progress = Instant::now() + PROGRESS_EVERY;
                    progress(&farm, &mut reported).into_iter().for_each(|e| events(e));
                }
                if Instant::now() >= next_compaction {
                    if let Err(e) = queue.compact_all().await {
                        break Err(CoordinatorError::Persistence(e));
                    }
                    next_compaction = Instant::now() + config.checkpoint;
                }
            }
            _ = &mut shutdown => break Ok(()),
        }
    };
    // Journals compacted so that the next start reads one snapshot a job.
    let compacted = queue.compact_all().await;
    if let Some(d) = dashboard {
        d.abort();
    }
    serving.stop().await?;
    outcome?;
    compacted.map_err(CoordinatorError::Persistence)
}
