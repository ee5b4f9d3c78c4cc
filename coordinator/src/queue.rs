//! The long-lived coordinator: a durable queue of jobs in a state folder, served to workers
//! that stay connected between jobs.
//!
//! The state folder holds:
//! - `queue.json`: every job's [`JobRecord`] (id, name, priority, phase, order, size), written
//!   atomically on every change;
//! - `chunks/<sha256>`: bundle chunks uploaded by `tessera submit`, shared by jobs, removed once
//!   no live job needs them;
//! - `jobs/<id>/job.pb`: the submission (the bundle's manifest and the settings);
//!   `jobs/<id>/journal/`: the job's journal while it is live (every merged batch is durable
//!   there before it is acknowledged); `jobs/<id>/image.exr`: its image once done or cancelled;
//! - `token` (a generated token) and `queue.lock` (one service per folder).
//!
//! Killed at any moment, the service restarts from these: every live job reopens its journal and
//! continues where it was, and ends with the same bytes.

use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime};

use prost::Message;
use tessera_job::bundle::{ChunkHash, Manifest};
use tessera_job::identity::{hex, short_id as short};
use tessera_job::{JobSpec, Plan, RenderSettings, exr};
use tessera_proto::SubmitJobRequest;

use crate::bundles::BundleServer;
use crate::events::{Event, Events};
use crate::farm::{Farm, FarmJob, JobRecord, LiveJob, Phase};
use crate::job::JobState;
use crate::journal::{Journal, JournalWriter};
use crate::open::{check_plan, resume, wire_job};

/// The queue file in the state folder.
pub(crate) const QUEUE_FILE: &str = "queue.json";

/// How a long-lived coordinator is set up.
#[derive(Clone, Debug)]
pub struct ServiceConfig {
    pub state_dir: PathBuf,
    /// The shared token every call and every dashboard control must present; `None`: none.
    pub token: Option<String>,
    /// TLS certificate chain and private key (PEM), for gRPC and the dashboard alike.
    pub tls: Option<(Vec<u8>, Vec<u8>)>,
    /// The size of the chunks bundles are served to workers in.
    pub chunk_bytes: usize,
    /// How often every live job's journal is compacted to one snapshot.
    pub checkpoint: Duration,
}

/// The queue, shared by the gRPC services, the dashboard and the run loop.
pub(crate) struct Queue {
    pub farm: Arc<Mutex<Farm>>,
    pub dir: PathBuf,
    pub chunk_bytes: usize,
    pub events: Events,
    pub token: Option<String>,
    /// One admission or change of the queue file at a time.
    writing: tokio::sync::Mutex<()>,
    /// Woken when a batch merges or a job changes: the run loop looks for jobs to retire.
    pub changed: Arc<tokio::sync::Notify>,
    /// Names temporary images of fetches in progress.
    fetches: AtomicU64,
    pub started: Instant,
}

fn unix_now() -> u64 {
    SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs())
}

impl Queue {
    pub fn new(farm: Arc<Mutex<Farm>>, config: &ServiceConfig, events: Events) -> Queue {
        Queue {
            farm,
            dir: config.state_dir.clone(),
            chunk_bytes: config.chunk_bytes,
            events,
            token: config.token.clone(),
            writing: tokio::sync::Mutex::new(()),
            changed: Arc::new(tokio::sync::Notify::new()),
            fetches: AtomicU64::new(0),
            started: Instant::now(),
        }
    }

    fn chunk_path(&self, hash: &ChunkHash) -> PathBuf {
        self.dir.join("chunks").join(hex(hash))
    }

    fn job_dir(&self, id: &str) -> PathBuf {
        self.dir.join("jobs").join(id)
    }

    pub fn image_path(&self, id: &str) -> PathBuf {
        self.job_dir(id).join("image.exr")
    }

    pub fn has_chunk(&self, hash: &ChunkHash) -> bool {
        self.chunk_path(hash).is_file()
    }

    /// Store a chunk (checked against its hash by the caller), durably.
    pub fn put_chunk(&self, hash: &ChunkHash, bytes: &[u8]) -> std::io::Result<()> {
        let path = self.chunk_path(hash);
        if path.is_file() {
            return Ok(());
        }
        std::fs::create_dir_all(self.dir.join("chunks"))?;
        exr::write_atomically(&path, |w| std::io::Write::write_all(w, bytes))
    }

    fn read_chunk(&self, hash: &ChunkHash) -> Result<Vec<u8>, String> {
        let path = self.chunk_path(hash);
        let bytes = std::fs::read(&path).map_err(|e| {
            format!(
                "chunk {} is not on the coordinator ({e}): upload it",
                hex(hash)
            )
        })?;
        if tessera_job::bundle::chunk_hash(&bytes) != *hash {
            return Err(format!("{} does not match its hash", path.display()));
        }
        Ok(bytes)
    }

    /// Check a submission (blocking: it reads the bundle's chunks and checks the scene).
    pub(crate) fn check(&self, request: &SubmitJobRequest) -> Result<Checked, String> {
        let manifest = Manifest::try_from(
            request
                .manifest
                .clone()
                .ok_or("the submission has no bundle manifest")?,
        )
        .map_err(|e| format!("the bundle's manifest: {e}"))?;
        let bundle = manifest
            .assemble(|h| self.read_chunk(h))
            .map_err(|e| e.to_string())?;
        let description = tessera_scene::load(&bundle).map_err(|e| e.to_string())?;
        let settings = RenderSettings::try_from(
            request
                .settings
                .ok_or("the submission carries no render settings")?,
        )
        .map_err(|e| format!("the settings: {e}"))?;
        let (width, height) = (description.width, description.height);
        check_plan(
            width,
            height,
            &settings,
            request.tile_size,
            request.batch_spp,
        )
        .map_err(|e| e.to_string())?;
        let spec = JobSpec {
            bundle_hash: bundle.content_hash(),
            width,
            height,
            settings,
            tile_size: request.tile_size,
            batch_spp: request.batch_spp,
        };
        let name = if request.name.trim().is_empty() {
            bundle.name.clone()
        } else {
            request.name.trim().chars().take(128).collect()
        };
        Ok(Checked { bundle, spec, name })
    }

    /// Open a checked job (blocking: it opens the journal, resuming it if there is one).
    pub(crate) fn open(
        &self,
        checked: Checked,
        request: &SubmitJobRequest,
        record: Option<JobRecord>,
        seq: u64,
    ) -> Result<FarmJob, String> {
        let Checked { bundle, spec, name } = checked;
        let id = spec.queued_id();
        let settings = spec.settings;
        let mut plan = Plan::new(
            spec.width,
            spec.height,
            spec.tile_size,
            settings.spp,
            spec.batch_spp,
        );
        let journal_dir = self.job_dir(&id).join("journal");
        let (journal, film, merged) =
            resume(Some(&journal_dir), false, &spec, &mut plan, &self.events)
                .map_err(|e| e.to_string())?;
        let state = JobState::new(plan, film, &merged);
        let record = record.unwrap_or(JobRecord {
            id: id.clone(),
            name,
            priority: request.priority,
            phase: Phase::Active,
            seq,
            submitted_unix: unix_now(),
            width: spec.width,
            height: spec.height,
            spp: settings.spp,
            samples_done: 0,
            samples_total: state.total_samples(),
        });
        if record.id != id {
            return Err(format!(
                "the queue names job {} but its submission is job {id}",
                record.id
            ));
        }
        let wire = wire_job(&spec, id.clone());
        let bundle = Arc::new(BundleServer::new(Arc::new(bundle), self.chunk_bytes));
        Ok(FarmJob {
            record,
            live: Some(LiveJob::new(
                spec,
                state,
                wire,
                bundle,
                journal.map(JournalWriter::start),
            )),
        })
    }

    /// The queue file's contents now.
    fn records(&self) -> Vec<JobRecord> {
        let farm = self.farm.lock().expect("farm lock");
        farm.jobs()
            .iter()
            .map(|j| JobRecord {
                samples_done: j.samples_done(),
                ..j.record.clone()
            })
            .collect()
    }

    /// Write the queue file (atomically).
    fn save(&self) -> Result<(), String> {
        let json = serde_json::to_vec_pretty(&self.records()).map_err(|e| e.to_string())?;
        let path = self.dir.join(QUEUE_FILE);
        exr::write_atomically(&path, |w| std::io::Write::write_all(w, &json))
            .map_err(|e| format!("cannot write {}: {e}", path.display()))
    }

    /// Queue a submitted job (or find it queued already). Returns its index and whether it was
    /// there before.
    pub async fn submit(
        self: &Arc<Self>,
        request: SubmitJobRequest,
    ) -> Result<(usize, bool), String> {
        let _writing = self.writing.lock().await;
        let seq = {
            let farm = self.farm.lock().expect("farm lock");
            farm.jobs().iter().map(|j| j.record.seq).max().unwrap_or(0) + 1
        };
        let queue = self.clone();
        let opened = tokio::task::spawn_blocking(move || {
            let checked = queue.check(&request)?;
            let id = checked.spec.queued_id();
            if let Ok(i) = queue.farm.lock().expect("farm lock").find(&id) {
                return Ok::<_, String>(Err(i));
            }
            // The submission first, then the journal, then the queue file that names it.
            let dir = queue.job_dir(&id);
            std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
            exr::write_atomically(&dir.join("job.pb"), |w| {
                std::io::Write::write_all(w, &request.encode_to_vec())
            })
            .map_err(|e| format!("cannot keep the submission: {e}"))?;
            Ok(Ok(queue.open(checked, &request, None, seq)?))
        })
        .await
        .map_err(|e| e.to_string())??;
        let job = match opened {
            Ok(job) => job,
            Err(existing) => return Ok((existing, true)),
        };
        let mut farm = self.farm.lock().expect("farm lock");
        let event = Event::JobQueued {
            job_id: job.record.id.clone(),
            name: job.record.name.clone(),
            priority: job.record.priority,
        };
        farm.add(job);
        let index = farm.jobs().len() - 1;
        drop(farm);
        self.save()?;
        (self.events)(event);
        self.changed.notify_one();
        Ok((index, false))
    }

    /// Pause, resume, cancel or reprioritise a job; returns its index.
    pub async fn control(
        &self,
        id: &str,
        action: tessera_proto::JobAction,
        priority: i32,
    ) -> Result<usize, String> {
        use tessera_proto::JobAction;
        let _writing = self.writing.lock().await;
        let (index, event) = {
            let mut farm = self.farm.lock().expect("farm lock");
            let i = farm.find(id)?;
            let job = farm.job_mut(i);
            let phase = job.record.phase;
            let finished = matches!(phase, Phase::Done | Phase::Cancelled);
            match action {
                _ if finished => {
                    return Err(format!(
                        "job {} is {} already",
                        short(&job.record.id),
                        job.state_name()
                    ));
                }
                JobAction::Pause => job.record.phase = Phase::Paused,
                JobAction::Resume => job.record.phase = Phase::Active,
                JobAction::Cancel => job.record.phase = Phase::Cancelled,
                JobAction::Priority => job.record.priority = priority,
                JobAction::Unspecified => return Err("no action given".into()),
            }
            let what = match action {
                JobAction::Priority => format!("priority {priority}"),
                _ => job.state_name().to_string(),
            };
            (
                i,
                Event::JobChanged {
                    job_id: job.record.id.clone(),
                    name: job.record.name.clone(),
                    change: what,
                },
            )
        };
        if action == JobAction::Cancel {
            self.retire(index).await?;
        } else {
            self.save()?;
        }
        (self.events)(event);
        self.changed.notify_one();
        Ok(index)
    }

    /// A job done or cancelled leaves the farm: its image is written to its folder (if it has
    /// any sample), then it stops being live (its journal removed, its bundle's chunks freed if
    /// no live job shares them). Its phase is set already, so its film takes no more merges; it
    /// stays live until its image is on disk, so that a fetch meanwhile still finds it.
    async fn retire(&self, index: usize) -> Result<(), String> {
        let (film, stamp, id) = {
            let farm = self.farm.lock().expect("farm lock");
            let job = farm.job(index);
            let Some(live) = &job.live else {
                return Ok(());
            };
            let stamp = exr::Stamp {
                image_id: live.spec.image_id(),
                samples: live.state.counters().samples_merged,
            };
            (live.state.film().clone(), stamp, job.record.id.clone())
        };
        let image = self.image_path(&id);
        if stamp.samples > 0 {
            tokio::task::spawn_blocking(move || exr::write_film(&image, &film, &stamp))
                .await
                .map_err(|e| e.to_string())?
                .map_err(|e| e.to_string())?;
        }
        let live = self.farm.lock().expect("farm lock").retire(index);
        // The journal's writer stops before its file goes.
        drop(live);
        let journal_dir = self.job_dir(&id).join("journal");
        tokio::task::spawn_blocking(move || Journal::remove(&journal_dir))
            .await
            .map_err(|e| e.to_string())?
            .map_err(|e| e.to_string())?;
        self.save()?;
        self.free_chunks();
        Ok(())
    }

    /// Remove the chunks no live job's bundle uses.
    fn free_chunks(&self) {
        let keep: std::collections::HashSet<String> = {
            let farm = self.farm.lock().expect("farm lock");
            farm.jobs()
                .iter()
                .filter(|j| j.live.is_some())
                .filter_map(|j| self.read_request(&j.record.id).ok())
                .filter_map(|r| r.manifest)
                .flat_map(|m| m.files.into_iter().flat_map(|f| f.chunks))
                .map(|h| hex(&h))
                .collect()
        };
        let Ok(entries) = std::fs::read_dir(self.dir.join("chunks")) else {
            return;
        };
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().to_string();
            if name.len() == 64 && !keep.contains(&name) {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }

    pub(crate) fn read_request(&self, id: &str) -> Result<SubmitJobRequest, String> {
        let path = self.job_dir(id).join("job.pb");
        let bytes = std::fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        SubmitJobRequest::decode(bytes.as_slice()).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// The job's image now, as a file to read: its final image, or the current one written
    /// to a temporary file (`true`: remove it once read).
    pub async fn image(&self, id: &str) -> Result<(PathBuf, bool), String> {
        let (film, stamp, job_id) = {
            let farm = self.farm.lock().expect("farm lock");
            let job = farm.job(farm.find(id)?);
            match &job.live {
                None => (None, None, job.record.id.clone()),
                Some(live) => (
                    Some(live.state.film().clone()),
                    Some(exr::Stamp {
                        image_id: live.spec.image_id(),
                        samples: live.state.counters().samples_merged,
                    }),
                    job.record.id.clone(),
                ),
            }
        };
        let (Some(film), Some(stamp)) = (film, stamp) else {
            let path = self.image_path(&job_id);
            return if path.is_file() {
                Ok((path, false))
            } else {
                Err(format!(
                    "job {} ended with no sample merged: it has no image",
                    short(&job_id)
                ))
            };
        };
        if stamp.samples == 0 {
            return Err(format!("job {} has no sample merged yet", short(&job_id)));
        }
        let n = self.fetches.fetch_add(1, Ordering::Relaxed);
        let path = self.job_dir(&job_id).join(format!("fetch-{n}.exr"));
        let out = path.clone();
        tokio::task::spawn_blocking(move || exr::write_film(&out, &film, &stamp))
            .await
            .map_err(|e| e.to_string())?
            .map_err(|e| e.to_string())?;
        Ok((path, true))
    }

    /// Retire every live job that is complete.
    pub(crate) async fn retire_completed(&self) -> Result<(), String> {
        let complete: Vec<usize> = {
            let mut farm = self.farm.lock().expect("farm lock");
            let mut out = Vec::new();
            for (i, job) in farm.jobs_mut().iter_mut().enumerate() {
                if job.live.as_ref().is_some_and(|l| l.state.is_complete()) {
                    job.record.phase = Phase::Done;
                    out.push(i);
                }
            }
            out
        };
        for i in complete {
            let started = self.started;
            self.retire(i).await?;
            let (id, name, samples) = {
                let farm = self.farm.lock().expect("farm lock");
                let r = &farm.job(i).record;
                (r.id.clone(), r.name.clone(), r.samples_done)
            };
            (self.events)(Event::JobDone {
                job_id: id.clone(),
                name,
                samples,
                seconds: started.elapsed().as_secs_f64(),
                image: self.image_path(&id),
            });
        }
        Ok(())
    }

    /// Compact every live job's journal to one snapshot.
    pub(crate) async fn compact_all(&self) -> Result<(), String> {
        let waits: Vec<_> = {
            let farm = self.farm.lock().expect("farm lock");
            farm.jobs()
                .iter()
                .filter_map(|j| j.live.as_ref())
                .filter_map(|l| {
                    l.journal
                        .as_ref()
                        .map(|j| j.queue_compact(l.state.film().clone(), l.state.coverage()))
                })
                .collect()
        };
        for w in waits {
            w.await
                .unwrap_or_else(|_| Err("the journal thread is gone".into()))?;
        }
        Ok(())
    }
}

/// A submission, checked.
pub(crate) struct Checked {
    bundle: tessera_job::Bundle,
    spec: JobSpec,
    name: String,
}
