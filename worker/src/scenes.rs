//! What a job renders with: its description from the coordinator, its scene (the BVH built
//! once per scene, kept across jobs by the bundle's content hash), its bundle fetched by hash
//! with only the chunks the disk cache lacks.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use tessera_job::bundle::{Assembly, ChunkHash, Manifest};
use tessera_job::{Bundle, ESTIMATOR_VERSION, RenderSettings};
use tessera_proto::{DescribeJobRequest, FetchChunksRequest, FetchManifestRequest};
use tessera_render::{LightSamplers, Scene};

use crate::cache;
use crate::client::Client;
use crate::events::{Event, Events};

/// Scenes loaded, by their bundle's content hash.
pub(crate) type Scenes = Arc<Mutex<HashMap<Vec<u8>, Arc<Scene>>>>;

/// What a worker renders a job's batches with.
pub(crate) struct JobContext {
    pub scene: Arc<Scene>,
    /// Built once per job (a light hierarchy is not free).
    pub lights: Arc<LightSamplers>,
    pub settings: RenderSettings,
}

/// Loads what a job needs: its description from the coordinator, its scene from the scenes
/// already loaded, else from the bundle cache and the coordinator.
#[derive(Clone)]
pub(crate) struct Loader {
    pub(crate) scenes: Scenes,
    pub(crate) cache: Option<Arc<cache::ChunkCache>>,
    pub(crate) events: Events,
}

impl Loader {
    pub(crate) async fn load(
        &self,
        mut client: Client,
        worker_id: String,
        job_id: String,
    ) -> Result<Arc<JobContext>, String> {
        let job = client
            .describe_job(DescribeJobRequest {
                worker_id: worker_id.clone(),
                job_id: job_id.clone(),
            })
            .await
            .map_err(|s| format!("describing job {job_id}: {}", s.message()))?
            .into_inner();
        if job.estimator_version != ESTIMATOR_VERSION {
            return Err(format!(
                "job {job_id}'s sums come from estimator version {}, this worker renders version {ESTIMATOR_VERSION}",
                job.estimator_version
            ));
        }
        let settings = RenderSettings::try_from(job.settings.ok_or("the job carries no settings")?)
            .map_err(|e| format!("the job's settings: {e}"))?;
        let known = self
            .scenes
            .lock()
            .expect("scenes lock")
            .get(&job.bundle_hash)
            .cloned();
        let scene = match known {
            Some(s) => s,
            None => {
                let s = fetch_scene(
                    &mut client,
                    &worker_id,
                    &job.bundle_hash,
                    self.cache.as_deref(),
                    &self.events,
                )
                .await?;
                (self.events)(Event::SceneLoaded {
                    name: s.name.clone(),
                    triangles: s.triangle_count(),
                    job_id: job_id.clone(),
                });
                let mut scenes = self.scenes.lock().expect("scenes lock");
                // Scenes no job context holds any more go: a farm's jobs come and go.
                scenes.retain(|_, s| Arc::strong_count(s) > 1);
                scenes.insert(job.bundle_hash.clone(), s.clone());
                s
            }
        };
        let for_lights = scene.clone();
        let lights = tokio::task::spawn_blocking(move || {
            LightSamplers::new(settings.light_sampler, &for_lights.emitters)
        })
        .await
        .map_err(|e| e.to_string())?;
        Ok(Arc::new(JobContext {
            scene,
            lights: Arc::new(lights),
            settings,
        }))
    }
}

/// Fetch the bundle (see [`fetch_bundle`]), then load the scene (BVH included) off the async
/// threads.
async fn fetch_scene(
    client: &mut Client,
    worker_id: &str,
    hash: &[u8],
    cache: Option<&cache::ChunkCache>,
    events: &Events,
) -> Result<Arc<Scene>, String> {
    let (bundle, fetched) = fetch_bundle(client, worker_id, hash, cache).await?;
    events(fetched);
    let scene = tokio::task::spawn_blocking(move || Scene::load_owned(bundle))
        .await
        .map_err(|e| e.to_string())?
        .map_err(|e| e.to_string())?;
    Ok(Arc::new(scene))
}

/// Fetch the bundle with content hash `hash`: its manifest, then only the chunks the cache
/// lacks (streamed; each checked against its hash and stored), the rest read from the cache;
/// the whole checked against `hash`. Returns it and the [`Event::BundleFetched`] to publish.
pub(crate) async fn fetch_bundle(
    client: &mut Client,
    worker_id: &str,
    hash: &[u8],
    cache: Option<&cache::ChunkCache>,
) -> Result<(Bundle, Event), String> {
    let start = Instant::now();
    let manifest = client
        .fetch_manifest(FetchManifestRequest {
            worker_id: worker_id.to_string(),
            bundle_hash: hash.to_vec(),
        })
        .await
        .map_err(|s| format!("fetching the bundle's manifest: {}", s.message()))?
        .into_inner();
    let manifest =
        Manifest::try_from(manifest).map_err(|e| format!("the bundle's manifest: {e}"))?;
    let mut assembly = Assembly::new(&manifest).map_err(|e| e.to_string())?;
    let distinct: Vec<ChunkHash> = manifest.distinct_chunks().iter().map(|d| d.0).collect();
    if let Some(cache) = cache {
        for h in &distinct {
            if let Some(bytes) = cache.get(h) {
                assembly.place(h, &bytes).map_err(|e| e.to_string())?;
            }
        }
    }
    let missing: Vec<ChunkHash> = distinct
        .iter()
        .copied()
        .filter(|h| assembly.needs(h))
        .collect();
    let mut fetched_bytes = 0u64;
    if !missing.is_empty() {
        let mut stream = client
            .fetch_chunks(FetchChunksRequest {
                worker_id: worker_id.to_string(),
                bundle_hash: hash.to_vec(),
                chunks: missing.iter().map(|h| h.to_vec()).collect(),
            })
            .await
            .map_err(|s| format!("fetching the bundle's chunks: {}", s.message()))?
            .into_inner();
        while let Some(chunk) = stream
            .message()
            .await
            .map_err(|s| format!("fetching the bundle's chunks: {}", s.message()))?
        {
            let h = ChunkHash::try_from(chunk.hash.as_slice())
                .map_err(|_| "the coordinator sent a chunk hash of the wrong length")?;
            assembly.place(&h, &chunk.data).map_err(|e| e.to_string())?;
            fetched_bytes += chunk.data.len() as u64;
            if let Some(cache) = cache {
                cache.put(&h, &chunk.data)?;
            }
        }
    }
    let bundle = assembly.finish().map_err(|e| e.to_string())?;
    if bundle.content_hash().as_slice() != hash {
        return Err("the bundle received does not match its content hash".into());
    }
    if let Some(cache) = cache {
        cache.evict(&distinct.iter().copied().collect());
    }
    let fetched = Event::BundleFetched {
        bytes: manifest.size(),
        chunks: distinct.len(),
        fetched_chunks: missing.len(),
        fetched_bytes,
        seconds: start.elapsed().as_secs_f64(),
    };
    Ok((bundle, fetched))
}
