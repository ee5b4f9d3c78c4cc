//! Serving the job's scene bundle in chunks addressed by hash: the manifest (every file as a
//! list of chunk hashes) is computed once, when a worker first asks (off the async threads: it
//! hashes every byte; `tessera render`'s own worker never asks); a chunk request streams the chunks asked for, each
//! copied out of the one bundle in memory as its message is sent, so serving any number of
//! workers holds at most a few chunks per stream besides the bundle itself.

use std::collections::HashMap;
use std::ops::Range;
use std::sync::Arc;

use tessera_job::Bundle;
use tessera_job::bundle::ChunkHash;
use tessera_proto::{BundleChunk, BundleManifest};

/// Chunks in flight per stream: the sender waits while this many are queued.
const IN_FLIGHT: usize = 2;

/// The bundle, and once asked for, its manifest and where each chunk's bytes are.
pub struct BundleServer {
    bundle: Arc<Bundle>,
    chunk_bytes: usize,
    index: tokio::sync::OnceCell<Index>,
}

struct Index {
    manifest: BundleManifest,
    /// Chunk hash → (file path, byte range).
    places: HashMap<ChunkHash, (String, Range<usize>)>,
}

impl BundleServer {
    /// Serve `bundle` in chunks of `chunk_bytes`.
    pub fn new(bundle: Arc<Bundle>, chunk_bytes: usize) -> BundleServer {
        BundleServer {
            bundle,
            chunk_bytes,
            index: tokio::sync::OnceCell::new(),
        }
    }

    async fn index(&self) -> &Index {
        self.index
            .get_or_init(|| async {
                let (bundle, chunk_bytes) = (self.bundle.clone(), self.chunk_bytes);
                tokio::task::spawn_blocking(move || {
                    let manifest = bundle.manifest(chunk_bytes);
                    let places = manifest
                        .distinct_chunks()
                        .into_iter()
                        .map(|(h, f, c)| {
                            (
                                h,
                                (manifest.files[f].path.clone(), manifest.chunk_range(f, c)),
                            )
                        })
                        .collect();
                    Index {
                        manifest: BundleManifest::from(&manifest),
                        places,
                    }
                })
                .await
                .expect("the manifest task")
            })
            .await
    }

    pub async fn manifest(&self) -> BundleManifest {
        self.index().await.manifest.clone()
    }

    /// The requested hashes, checked: each 32 bytes and a chunk of this bundle.
    pub async fn check_request(
        &self,
        hashes: &[Vec<u8>],
    ) -> Result<Vec<ChunkHash>, ChunkRequestError> {
        let places = &self.index().await.places;
        if hashes.len() > places.len() {
            return Err(ChunkRequestError::TooMany {
                asked: hashes.len(),
                has: places.len(),
            });
        }
        hashes
            .iter()
            .map(|h| {
                ChunkHash::try_from(h.as_slice())
                    .ok()
                    .filter(|h| places.contains_key(h))
                    .ok_or(ChunkRequestError::NotInBundle)
            })
            .collect()
    }

    /// Stream the chunks `hashes` (checked by [`BundleServer::check_request`]) in order.
    pub fn stream(
        self: &Arc<Self>,
        hashes: Vec<ChunkHash>,
    ) -> tokio_stream::wrappers::ReceiverStream<Result<BundleChunk, tonic::Status>> {
        let (tx, rx) = tokio::sync::mpsc::channel(IN_FLIGHT);
        let server = self.clone();
        tokio::spawn(async move {
            let places = &server.index().await.places;
            for hash in hashes {
                let (path, range) = &places[&hash];
                let data = server.bundle.files[path][range.clone()].to_vec();
                let chunk = BundleChunk {
                    hash: hash.to_vec(),
                    data,
                };
                if tx.send(Ok(chunk)).await.is_err() {
                    // The worker went away.
                    return;
                }
            }
        });
        tokio_stream::wrappers::ReceiverStream::new(rx)
    }
}

/// Why a worker's request for chunks is refused.
#[derive(Debug, thiserror::Error)]
pub enum ChunkRequestError {
    #[error("{asked} chunks asked for, the bundle has {has}")]
    TooMany { asked: usize, has: usize },
    #[error("a chunk hash that is not in the bundle")]
    NotInBundle,
}
