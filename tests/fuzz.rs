//! Mutational fuzzing of everything the outside world can hand us: the scene loader (TOML +
//! OBJ + MTL) and every RPC message the coordinator accepts. `cargo fuzz` needs a nightly
//! toolchain, which this project's machines cannot fetch, so this is an equivalent on stable
//! Rust: a seeded mutator (bit flips, random bytes, insertions, deletions, duplications, and a
//! dictionary of hostile tokens) over valid seed inputs, each input run under `catch_unwind`.
//! No panic, no hang, no non-finite output.
//!
//! Each target runs for `TESSERA_FUZZ_SECS` seconds (default 10); a longer run:
//! `TESSERA_FUZZ_SECS=600 cargo test --release --test fuzz -- --nocapture`.

mod common;

use std::collections::HashSet;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::time::{Duration, Instant};

use common::*;
use prost::Message;
use tessera_coordinator::JobState;
use tessera_job::PathStats;
use tessera_job::{BatchId, Plan};
use tessera_job::{Bundle, Film, Tile};
use tessera_render::LightSamplers;
use tessera_render::Scene;

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        tessera_render::sampler::mix64(self.0)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

const TOKENS: &[&str] = &[
    "nan",
    "inf",
    "-inf",
    "-1",
    "0",
    "1e39",
    "-1e39",
    "4294967296",
    "18446744073709551616",
    "1e-45",
    "\n",
    " ",
    "=",
    "[",
    "]",
    "\"",
    "#",
    "\\",
    "/",
    "..",
    "../",
    "/etc/passwd",
    "f 1 2 3\n",
    "f -1 -2 -3\n",
    "f 0 0 0\n",
    "v 1e30 1e30 1e30\n",
    "v nan 0 0\n",
    "mtllib ../x.mtl\n",
    "mtllib /abs.mtl\n",
    "usemtl nope\n",
    "newmtl a\n",
    "Kd 2 2 2\n",
    "Ke -1 0 0\n",
    "Ke 1e38 1e38 1e38\n",
    "map_Kd x.png\n",
    "width = 0\n",
    "spp = 0\n",
    "max_depth = 1\n",
    "[[mesh]]\nobj = \"m.obj\"\n",
    "\u{fffd}",
    "\0",
];

fn mutate(rng: &mut Rng, input: &[u8]) -> Vec<u8> {
    let mut out = input.to_vec();
    for _ in 0..1 + rng.below(4) {
        let at = rng.below(out.len() + 1);
        match rng.below(7) {
            0 if !out.is_empty() => {
                let i = at.min(out.len() - 1);
                out[i] ^= 1 << rng.below(8);
            }
            1 if !out.is_empty() => {
                let i = at.min(out.len() - 1);
                out[i] = rng.next() as u8;
            }
            2 => {
                let n = 1 + rng.below(8);
                let bytes: Vec<u8> = (0..n).map(|_| rng.next() as u8).collect();
                out.splice(at..at, bytes);
            }
            3 if !out.is_empty() => {
                let end = (at + 1 + rng.below(32)).min(out.len());
                out.drain(at.min(end)..end);
            }
            4 if !out.is_empty() => {
                let start = rng.below(out.len());
                let end = (start + 1 + rng.below(64)).min(out.len());
                let piece = out[start..end].to_vec();
                out.splice(at..at, piece);
            }
            _ => {
                let t = TOKENS[rng.below(TOKENS.len())].as_bytes().to_vec();
                out.splice(at..at, t);
            }
        }
    }
    out
}

fn budget() -> Duration {
    let secs = std::env::var("TESSERA_FUZZ_SECS")
        .ok()
        .and_then(|s| s.parse::<f64>().ok())
        .unwrap_or(10.0);
    Duration::from_secs_f64(secs)
}

fn seed_bundles() -> Vec<Bundle> {
    let mut out = vec![tessera_scene::bundle::embedded_default()];
    for s in [
        "scenes/three-lights/scene.toml",
        "scenes/hard/degenerate/scene.toml",
        "scenes/hard/dynamic-range/both.toml",
    ] {
        out.push(tessera_scene::bundle::read(&repo().join(s)).unwrap());
    }
    out
}

#[test]
fn fuzz_the_scene_loader() {
    let seeds = seed_bundles();
    let mut rng = Rng(0x5eed_0001);
    let (start, limit) = (Instant::now(), budget());
    let (mut runs, mut loaded) = (0u64, 0u64);
    while start.elapsed() < limit {
        let mut bundle = seeds[rng.below(seeds.len())].clone();
        let keys: Vec<String> = bundle.files.keys().cloned().collect();
        let key = &keys[rng.below(keys.len())];
        let mutated = mutate(&mut rng, &bundle.files[key]);
        bundle.files.insert(key.clone(), mutated.clone());
        let outcome = catch_unwind(AssertUnwindSafe(|| {
            let scene = Scene::load(&bundle).ok()?;
            // A loaded scene renders one finite sample.
            let lights = LightSamplers::new(scene.settings.light_sampler, &scene.emitters);
            let settings = tessera_job::RenderSettings {
                max_depth: Some(16),
                ..scene.settings
            };
            let tile = Tile {
                x: 0,
                y: 0,
                width: 1,
                height: 1,
            };
            let mut stats = PathStats::default();
            let sums = tessera_render::render::render_tile(
                &scene,
                &lights,
                &settings,
                &tile,
                0..2,
                &mut stats,
            );
            Some((sums[0].mean(), stats.non_finite))
        }));
        match outcome {
            Ok(Some((mean, non_finite))) => {
                loaded += 1;
                assert!(
                    mean.iter().all(|v| v.is_finite()) && non_finite == 0,
                    "non-finite output for {key}: {:?}",
                    String::from_utf8_lossy(&mutated)
                );
            }
            Ok(None) => {}
            Err(_) => panic!(
                "the loader panicked on {key}:\n{}",
                String::from_utf8_lossy(&mutated)
            ),
        }
        runs += 1;
    }
    eprintln!("scene loader: {runs} inputs, {loaded} loaded");
    assert!(runs > 100);
}

#[test]
fn fuzz_every_rpc_message_the_coordinator_accepts() {
    use tessera_proto::*;
    let plan = Plan::new(16, 8, 4, 4, 2);
    let mut state = JobState::new(plan, Film::new(16, 8), &HashSet::new());
    let now = Instant::now();
    let ids: Vec<String> = (0..3)
        .map(|i| state.join(&format!("w{i}"), "127.0.0.1:1", 1, now).unwrap())
        .collect();
    let sums = tessera_job::sums::encode_sums(&[tessera_job::PixelSum::default(); 16]);
    let seeds: Vec<(u8, Vec<u8>)> = vec![
        (
            0,
            JoinRequest {
                protocol_version: PROTOCOL_VERSION,
                worker_name: "x".into(),
                threads: 2,
                estimator_version: tessera_job::ESTIMATOR_VERSION,
            }
            .encode_to_vec(),
        ),
        (
            1,
            FetchBundleRequest {
                worker_id: ids[0].clone(),
                bundle_hash: vec![1; 32],
            }
            .encode_to_vec(),
        ),
        (
            2,
            LeaseRequest {
                worker_id: ids[0].clone(),
                samples_per_second: 1000.0,
                batches_in_hand: 3,
            }
            .encode_to_vec(),
        ),
        (
            3,
            HeartbeatRequest {
                worker_id: ids[1].clone(),
            }
            .encode_to_vec(),
        ),
        (
            4,
            SubmitRequest {
                worker_id: ids[0].clone(),
                batches: vec![BatchSums {
                    tile: 1,
                    pass: 0,
                    sums,
                    stats: Some(RenderStats {
                        rays: 5,
                        segments: 3,
                        paths: 2,
                        non_finite: 0,
                    }),
                }],
            }
            .encode_to_vec(),
        ),
        (
            5,
            LeaveRequest {
                worker_id: ids[2].clone(),
                reason: "bye".into(),
            }
            .encode_to_vec(),
        ),
    ];
    let mut rng = Rng(0x5eed_0002);
    let (start, limit) = (Instant::now(), budget());
    let mut runs = 0u64;
    while start.elapsed() < limit {
        let (kind, seed) = &seeds[rng.below(seeds.len())];
        let bytes = if rng.below(8) == 0 {
            (0..rng.below(256)).map(|_| rng.next() as u8).collect()
        } else {
            mutate(&mut rng, seed)
        };
        let t = now + Duration::from_millis(runs);
        let result = catch_unwind(AssertUnwindSafe(|| match kind {
            0 => {
                if let Ok(m) = JoinRequest::decode(bytes.as_slice()) {
                    let _ = state.join(&m.worker_name, "127.0.0.1:2", m.threads, t);
                }
            }
            1 => {
                if let Ok(m) = FetchBundleRequest::decode(bytes.as_slice()) {
                    let _ = state.heartbeat(&m.worker_id, t);
                }
            }
            2 => {
                if let Ok(m) = LeaseRequest::decode(bytes.as_slice()) {
                    let _ = state.lease(&m.worker_id, m.samples_per_second, m.batches_in_hand, t);
                }
            }
            3 => {
                if let Ok(m) = HeartbeatRequest::decode(bytes.as_slice()) {
                    let _ = state.heartbeat(&m.worker_id, t);
                }
            }
            4 => {
                if let Ok(m) = SubmitRequest::decode(bytes.as_slice()) {
                    for b in m.batches {
                        let s = b.stats.unwrap_or_default();
                        let stats = PathStats {
                            rays: s.rays,
                            segments: s.segments,
                            paths: s.paths,
                            non_finite: s.non_finite,
                            ..Default::default()
                        };
                        let _ = state.submit(
                            &m.worker_id,
                            BatchId {
                                tile: b.tile,
                                pass: b.pass,
                            },
                            &b.sums,
                            stats,
                            t,
                        );
                    }
                }
            }
            _ => {
                if let Ok(m) = LeaveRequest::decode(bytes.as_slice()) {
                    let _ = state.leave(&m.worker_id, &m.reason);
                }
            }
        }));
        assert!(result.is_ok(), "message kind {kind} panicked on {bytes:?}");
        state.expire(t);
        runs += 1;
    }
    assert!(
        state
            .film()
            .pixels
            .iter()
            .all(|p| p.mean().iter().all(|v| v.is_finite()))
    );
    eprintln!("rpc messages: {runs} inputs");
    assert!(runs > 1000);
}
