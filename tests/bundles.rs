//! Scene bundles in chunks addressed by hash, end to end: real coordinator and worker processes
//! on 127.0.0.1. The image is byte-identical at any chunk size; a worker's disk cache serves
//! every chunk it holds (across jobs and restarts), so a changed scene costs only the chunks of
//! the files that changed; `--prefetch` fills a cache and leaves.

mod common;

use std::path::Path;
use std::time::Duration;

use common::*;

/// The Cornell box copied into `dir/scene`, its scene file's path.
fn cornell_copy(dir: &Path) -> std::path::PathBuf {
    let scene = dir.join("scene");
    std::fs::create_dir_all(&scene).unwrap();
    for f in ["scene.toml", "cornell-box.obj", "cornell-box.mtl"] {
        std::fs::copy(repo().join("scenes/cornell-box").join(f), scene.join(f)).unwrap();
    }
    scene.join("scene.toml")
}

/// A worker of two threads whose chunk cache is `cache`.
fn cached_worker(dir: &Path, url: &str, cache: &Path) -> Proc {
    Proc::start(
        &[
            "worker",
            "--coordinator",
            url,
            "--threads",
            "2",
            "--cache",
            cache.to_str().unwrap(),
        ],
        dir,
    )
}

/// Render the job at `scene` with one worker using `cache`; returns the worker's
/// `bundle.fetched` event and the image's bytes.
fn farm_render(
    dir: &Path,
    scene: &Path,
    chunk_bytes: &str,
    cache: &Path,
) -> (serde_json::Value, Vec<u8>) {
    let scene = scene.to_str().unwrap();
    // Each run renders the job again: the last run's finished image would leave nothing to do.
    let _ = std::fs::remove_file(dir.join("farm.exr"));
    let (c, url) = coordinator(
        dir,
        &[
            scene,
            "--spp",
            "4",
            "--chunk-bytes",
            chunk_bytes,
            "--no-journal",
        ],
    );
    let w = cached_worker(dir, &url, cache);
    let fetched = w.wait_event("bundle.fetched", Duration::from_secs(60));
    let done = c.wait(Duration::from_secs(120));
    assert!(done.ok, "coordinator failed: {}", done.text());
    let w = w.wait(Duration::from_secs(30));
    assert!(w.ok, "the worker failed: {}", w.text());
    (fetched, std::fs::read(dir.join("farm.exr")).unwrap())
}

fn count(v: &serde_json::Value, field: &str) -> u64 {
    v[field]
        .as_u64()
        .unwrap_or_else(|| panic!("{field} in {v}"))
}

#[test]
fn any_chunk_size_gives_the_same_image_and_the_cache_serves_what_it_holds() {
    let dir = TempDir::new("bundles");
    let scene = cornell_copy(dir.path());
    let reference = {
        let out = run_tessera(
            dir.path(),
            &[
                "render",
                scene.to_str().unwrap(),
                "--spp",
                "4",
                "--no-journal",
                "-o",
                "single.exr",
            ],
        );
        assert!(out.ok, "{}", out.text());
        std::fs::read(dir.path().join("single.exr")).unwrap()
    };
    let size: u64 = ["scene.toml", "cornell-box.obj", "cornell-box.mtl"]
        .iter()
        .map(|f| {
            std::fs::metadata(dir.path().join("scene").join(f))
                .unwrap()
                .len()
        })
        .sum();
    let mut first_fetch = None;
    for (i, chunk_bytes) in ["1", "97", "4194304"].iter().enumerate() {
        // A fresh cache each time: every chunk comes over the network.
        let cache = dir.path().join(format!("cache-{i}"));
        let (fetched, image) = farm_render(dir.path(), &scene, chunk_bytes, &cache);
        assert_eq!(
            image, reference,
            "chunks of {chunk_bytes} bytes change the image"
        );
        assert_eq!(count(&fetched, "bytes"), size);
        // Every distinct chunk travels once: a chunk repeated in the bundle is fetched once.
        assert_eq!(count(&fetched, "fetched_chunks"), count(&fetched, "chunks"));
        match *chunk_bytes {
            // At most 256 distinct one-byte chunks.
            "1" => assert_eq!(count(&fetched, "fetched_bytes"), count(&fetched, "chunks")),
            // Each file one chunk: all bytes.
            "4194304" => assert_eq!(count(&fetched, "fetched_bytes"), size),
            _ => assert!(count(&fetched, "fetched_bytes") <= size),
        }
        if *chunk_bytes == "97" {
            first_fetch = Some((cache, count(&fetched, "chunks")));
        }
    }

    // The same scene again with a warm cache: nothing over the network.
    let (cache, chunks) = first_fetch.unwrap();
    let (fetched, image) = farm_render(dir.path(), &scene, "97", &cache);
    assert_eq!(image, reference);
    assert_eq!(count(&fetched, "fetched_chunks"), 0, "{fetched}");
    assert_eq!(count(&fetched, "chunks"), chunks);

    // A new job whose MTL differs in one colour: only the chunks that changed travel (an edit
    // that keeps the file's length changes only the chunks it falls in).
    let mtl = dir.path().join("scene/cornell-box.mtl");
    let text = std::fs::read_to_string(&mtl).unwrap();
    let edited = text.replacen("Kd 0.725 0.71 0.68", "Kd 0.700 0.71 0.68", 1);
    assert_ne!(edited, text, "the MTL has the colour this test edits");
    std::fs::write(&mtl, &edited).unwrap();
    let (fetched, _) = farm_render(dir.path(), &scene, "97", &cache);
    let changed: Vec<usize> = (0..edited.len().div_ceil(97))
        .filter(|i| {
            let r = i * 97..((i + 1) * 97).min(edited.len());
            edited.as_bytes()[r.clone()] != text.as_bytes()[r]
        })
        .collect();
    assert_eq!(changed.len(), 1, "a one-colour edit falls in one chunk");
    assert_eq!(count(&fetched, "fetched_chunks"), 1, "{fetched}");
    assert_eq!(count(&fetched, "fetched_bytes"), 97);
}

#[test]
fn prefetch_fills_the_cache_and_leaves() {
    let dir = TempDir::new("prefetch");
    let scene = cornell_copy(dir.path());
    let cache = dir.path().join("cache");
    let (c, url) = coordinator(
        dir.path(),
        &[
            scene.to_str().unwrap(),
            "--spp",
            "4",
            "--chunk-bytes",
            "64",
            "--no-journal",
        ],
    );
    let warm = run_tessera(
        dir.path(),
        &[
            "worker",
            "--coordinator",
            &url,
            "--cache",
            cache.to_str().unwrap(),
            "--prefetch",
        ],
    );
    assert!(warm.ok, "{}", warm.text());
    let fetched = warm
        .event("bundle.fetched")
        .expect("a bundle.fetched event");
    assert_eq!(count(fetched, "fetched_chunks"), count(fetched, "chunks"));
    assert_eq!(warm.event("worker.done").unwrap()["batches"], 0);
    // A worker on the warm cache renders the job without fetching a chunk.
    let w = cached_worker(dir.path(), &url, &cache);
    let fetched = w.wait_event("bundle.fetched", Duration::from_secs(60));
    assert_eq!(count(&fetched, "fetched_chunks"), 0, "{fetched}");
    assert!(c.wait(Duration::from_secs(120)).ok);
    assert!(w.wait(Duration::from_secs(30)).ok);
}
