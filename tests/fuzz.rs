//! Mutational fuzzing of everything the outside world can hand us: the scene loader (TOML +
//! OBJ + MTL, and Mitsuba 3 XML) and every RPC message the coordinator accepts. `cargo fuzz` needs a nightly
//! toolchain, which this project's machines cannot fetch, so this is an equivalent on stable
//! Rust: a seeded mutator (bit flips, random bytes, insertions, deletions, duplications, and a
//! dictionary of hostile tokens) over valid seed inputs, each input run under `catch_unwind`.
//! No panic, no hang, no non-finite output.
//!
//! Each target runs for `TESSERA_FUZZ_SECS` seconds (default 10); a longer run:
//! `TESSERA_FUZZ_SECS=600 cargo test --release --test fuzz -- --nocapture`.

mod common;

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::time::{Duration, Instant};

use common::*;
use prost::Message;
use tessera_job::PathStats;
use tessera_job::{Bundle, Tile};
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
    "<",
    ">",
    "/>",
    "$",
    "$spp",
    "<include filename=\"../x.xml\"/>",
    "<include filename=\"scene.xml\"/>",
    "<ref id=\"nope\"/>",
    "<float name=\"fov\" value=\"nan\"/>",
    "<integer name=\"width\" value=\"0\"/>",
    "<scale x=\"-1\"/>",
    "<scale value=\"0\"/>",
    "<emitter type=\"point\"/>",
    "<emitter type=\"spot\"><float name=\"cutoff_angle\" value=\"0\"/></emitter>",
    "<shape type=\"cube\"/>",
    "<bsdf type=\"roughconductor\"><float name=\"alpha\" value=\"0\"/></bsdf>",
    "<rgb name=\"radiance\" value=\"1e39\"/>",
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
        "scenes/mitsuba/cornell-box/scene.xml",
        "scenes/mitsuba/veach-ajar/scene.xml",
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
            let lights = scene.light_samplers(&scene.settings);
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

/// Passes a request's bytes through as they are: the fuzzer's messages reach the service
/// exactly as mutated, and tonic's own decoding is part of what is fuzzed.
#[derive(Clone, Copy, Default)]
struct RawCodec;

struct RawBytes;

impl tonic::codec::Encoder for RawBytes {
    type Item = Vec<u8>;
    type Error = tonic::Status;

    fn encode(
        &mut self,
        item: Vec<u8>,
        dst: &mut tonic::codec::EncodeBuf<'_>,
    ) -> Result<(), tonic::Status> {
        use bytes::BufMut;
        dst.put_slice(&item);
        Ok(())
    }
}

impl tonic::codec::Decoder for RawBytes {
    type Item = Vec<u8>;
    type Error = tonic::Status;

    fn decode(
        &mut self,
        src: &mut tonic::codec::DecodeBuf<'_>,
    ) -> Result<Option<Vec<u8>>, tonic::Status> {
        use bytes::Buf;
        let n = src.remaining();
        Ok(Some(src.copy_to_bytes(n).to_vec()))
    }
}

impl tonic::codec::Codec for RawCodec {
    type Encode = Vec<u8>;
    type Decode = Vec<u8>;
    type Encoder = RawBytes;
    type Decoder = RawBytes;

    fn encoder(&mut self) -> RawBytes {
        RawBytes
    }

    fn decoder(&mut self) -> RawBytes {
        RawBytes
    }
}

const PATHS: [&str; 6] = [
    "/tessera.v1.Coordinator/Join",
    "/tessera.v1.Coordinator/FetchManifest",
    "/tessera.v1.Coordinator/Lease",
    "/tessera.v1.Coordinator/Heartbeat",
    "/tessera.v1.Coordinator/Submit",
    "/tessera.v1.Coordinator/Leave",
];

/// Call RPC `path` with the raw message `bytes` (with the token, or none), failing the test if
/// it does not answer within 10 s.
async fn call_raw(
    grpc: &tonic::client::Grpc<tonic::transport::Channel>,
    path: &'static str,
    bytes: Vec<u8>,
    token: bool,
) -> Result<tonic::Response<Vec<u8>>, tonic::Status> {
    let mut grpc = grpc.clone();
    let mut request = tonic::Request::new(bytes);
    if token {
        request.metadata_mut().insert(
            tessera_proto::auth::AUTHORIZATION,
            tessera_proto::auth::bearer("fuzz-token").parse().unwrap(),
        );
    }
    grpc.ready().await.unwrap();
    let path = tonic::codegen::http::uri::PathAndQuery::from_static(path);
    tokio::time::timeout(Duration::from_secs(10), grpc.unary(request, path, RawCodec))
        .await
        .expect("a call hung")
}

/// Mutated messages to every RPC of a real coordinator service (its gRPC server on loopback,
/// tonic's decoding, the token check, the job state, the journal): no panic anywhere, no
/// call left hanging, the service still answers, and the image it writes is finite.
#[test]
fn fuzz_every_rpc_message_the_coordinator_accepts() {
    use tessera_proto::*;
    // Any panic on a thread of the service fails the test (the scene loader's test, running
    // beside this one, catches panics of the OBJ reader on purpose: those are not counted).
    let panics = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let seen = panics.clone();
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        if std::thread::current().name() != Some("fuzz_the_scene_loader") {
            seen.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        }
        default_hook(info);
    }));
    let dir = TempDir::new("fuzz-rpc");
    let bundle = tessera_scene::bundle::embedded_default();
    let description = tessera_scene::load(&bundle).unwrap();
    let job = tessera_coordinator::JobConfig {
        width: description.width,
        height: description.height,
        settings: tessera_job::RenderSettings {
            spp: 4,
            ..description.settings
        },
        bundle: std::sync::Arc::new(bundle),
        tile_size: 16,
        batch_spp: 2,
        output: dir.path().join("fuzz.exr"),
        state_dir: Some(dir.path().join("state")),
        fresh: true,
        overwrite: false,
        keep_journal: false,
        preview: None,
        frame: None,
    };
    let service = tessera_coordinator::ServiceConfig {
        store: None,
        token: Some("fuzz-token".into()),
        tls: None,
        chunk_bytes: 64,
        checkpoint: None,
        keep_finished: None,
    };
    let rt = tokio::runtime::Runtime::new().unwrap();
    let (runs, merged) = rt.block_on(async {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let url = format!("http://{}", listener.local_addr().unwrap());
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let serving = tokio::spawn(tessera_coordinator::run_one(
            listener,
            None,
            service,
            job,
            tessera_coordinator::events::discard(),
            async {
                let _ = stopped.await;
            },
        ));
        let channel = tonic::transport::Endpoint::from_shared(url)
            .unwrap()
            .connect()
            .await
            .unwrap();
        let grpc = tonic::client::Grpc::new(channel);
        let join = JoinRequest {
            protocol_version: PROTOCOL_VERSION,
            worker_name: "x".into(),
            threads: 2,
            estimator_version: tessera_job::ESTIMATOR_VERSION,
        };
        let mut ids = Vec::new();
        for _ in 0..3 {
            let reply = call_raw(&grpc, PATHS[0], join.encode_to_vec(), true)
                .await
                .unwrap();
            ids.push(
                JoinReply::decode(reply.get_ref().as_slice())
                    .unwrap()
                    .worker_id,
            );
        }
        let lease = LeaseRequest {
            worker_id: ids[0].clone(),
            samples_per_second: 1000.0,
            batches_in_hand: 3,
        };
        let leased = call_raw(&grpc, PATHS[2], lease.encode_to_vec(), true)
            .await
            .unwrap();
        let batch = LeaseReply::decode(leased.get_ref().as_slice())
            .unwrap()
            .batches
            .remove(0);
        let sums = tessera_job::sums::encode_sums(&vec![
            tessera_job::PixelSum::default();
            (batch.width * batch.height) as usize
        ]);
        let seeds: Vec<(usize, Vec<u8>)> = vec![
            (0, join.encode_to_vec()),
            (
                1,
                FetchManifestRequest {
                    worker_id: ids[0].clone(),
                    bundle_hash: vec![1; 32],
                }
                .encode_to_vec(),
            ),
            (2, lease.encode_to_vec()),
            (
                3,
                HeartbeatRequest {
                    worker_id: ids[1].clone(),
                    busy: 0.5,
                }
                .encode_to_vec(),
            ),
            (
                4,
                SubmitRequest {
                    worker_id: ids[0].clone(),
                    batches: vec![BatchSums {
                        job_id: batch.job_id.clone(),
                        tile: batch.tile,
                        pass: batch.pass,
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
            // Most calls carry the token, some none: both paths are fuzzed.
            let _ = call_raw(&grpc, PATHS[*kind], bytes, rng.below(16) != 0).await;
            runs += 1;
        }
        // Still answering.
        call_raw(&grpc, PATHS[0], join.encode_to_vec(), true)
            .await
            .expect("the service answers after fuzzing");
        let _ = stop.send(());
        let summary = serving.await.unwrap().unwrap();
        assert!(!summary.complete);
        (runs, summary.samples_done)
    });
    let _ = std::panic::take_hook();
    assert_eq!(
        panics.load(std::sync::atomic::Ordering::SeqCst),
        0,
        "the service panicked"
    );
    // The image written at shutdown is finite; with no sample merged none is written (an
    // image of nothing would replace what was there with black).
    let out = dir.path().join("fuzz.exr");
    if merged > 0 {
        let image = tessera_job::exr::read_rgb(&out).unwrap();
        assert!(image.rgb.iter().flatten().all(|v| v.is_finite()));
    } else {
        assert!(!out.exists(), "an image with no sample in it was written");
    }
    eprintln!("rpc messages: {runs} inputs, {merged} samples merged");
    assert!(runs > 1000);
}
