//! Where a job's files live: its journal, its image and preview, and the output's lock. A
//! queued job's are in its folder of the store; a one-job run's are the ones its command line
//! names.

use std::path::PathBuf;

use crate::output::OutputLock;

/// Where a job's files live.
#[derive(Debug)]
pub struct JobFiles {
    /// The journal's folder (`None`: no journal, nothing survives a crash).
    pub journal: Option<PathBuf>,
    /// Where the image is written once the job is done or cancelled.
    pub image: PathBuf,
    /// A tone-mapped PNG preview, written whenever the image is.
    pub preview: Option<PathBuf>,
    /// Also write the current image at every checkpoint and on shutdown: a one-job run's
    /// output, which its user watches (a queued job's current image is fetched instead).
    pub image_at_checkpoints: bool,
    /// Keep the journal once the job is complete (to add samples later).
    pub keep_journal: bool,
    /// The output's lock, held (never read) while the job is open in this process.
    pub _lock: Option<OutputLock>,
}

impl JobFiles {
    /// The journal's folder to remove once the job has ended: its journal, unless kept.
    pub(crate) fn journal_to_remove(&self) -> Option<PathBuf> {
        self.journal.clone().filter(|_| !self.keep_journal)
    }

    /// A queued job's files, in its folder of the store.
    pub(crate) fn queued(job_dir: PathBuf) -> JobFiles {
        JobFiles {
            journal: Some(job_dir.join("journal")),
            image: job_dir.join("image.exr"),
            preview: None,
            image_at_checkpoints: false,
            keep_journal: false,
            _lock: None,
        }
    }
}
