//! `tessera loadgen`: coordinator capacity. Starts a coordinator process on loopback with a job
//! of tiny batches, plays many workers against it (each leases a few batches at a time and
//! submits at once the real sums of one rendered batch of that tile size, so every result has
//! the size and shape of real work), and reports merged results per second and the
//! coordinator's CPU use, measured from /proc over the same interval. The coordinator keeps its
//! journal as usual (every result made durable before it is acknowledged).

use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow};
use clap::Args;
use tessera_proto::coordinator_client::CoordinatorClient;
use tessera_proto::{BatchSums, JoinRequest, LeaseRequest, PROTOCOL_VERSION, SubmitRequest};

#[derive(Args)]
pub struct LoadgenArgs {
    /// Simulated workers.
    #[arg(long, default_value_t = 64)]
    workers: u32,
    /// How long to measure.
    #[arg(long, default_value_t = 10.0)]
    seconds: f64,
    /// Tile side of the job (a result holds tile² pixels).
    #[arg(long, default_value_t = 8)]
    tile: u32,
}

/// CPU seconds (user + system) a process has used, from /proc/PID/stat.
fn cpu_seconds(pid: u32) -> Result<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .context("reading /proc (Linux only)")?;
    let after = stat
        .rsplit(')')
        .next()
        .ok_or_else(|| anyhow!("odd /proc stat"))?;
    let fields: Vec<&str> = after.split_whitespace().collect();
    let ticks: f64 = fields[11].parse::<f64>()? + fields[12].parse::<f64>()?;
    Ok(ticks / 100.0) // USER_HZ is 100 on Linux
}

pub fn run(args: LoadgenArgs) -> Result<()> {
    let exe = std::env::current_exe()?;
    let out = std::env::temp_dir().join(format!("tessera-loadgen-{}.exr", std::process::id()));
    let tile = args.tile.to_string();
    let mut coordinator = Command::new(&exe)
        .args([
            "coordinator",
            "--listen",
            "127.0.0.1:0",
            "--spp",
            "100000",
            "--batch-spp",
            "1",
            "--tile",
            &tile,
            "--log-format",
            "json",
            "-o",
        ])
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()?;
    let pid = coordinator.id();
    let mut events = crate::log::json_events(coordinator.stderr.take().expect("piped"));
    let url = events
        .by_ref()
        .find(|e| e["event"] == "listening")
        .and_then(|e| e["address"].as_str().map(|a| format!("http://{a}")))
        .ok_or_else(|| anyhow!("the coordinator did not start"))?;
    // Keep draining the coordinator's log so it never blocks on a full pipe.
    std::thread::spawn(move || for _ in events {});
    let sums = Arc::new(rendered_sums(args.tile)?);

    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    let merged = Arc::new(AtomicU64::new(0));
    let leases = Arc::new(AtomicU64::new(0));
    let stop = Arc::new(AtomicBool::new(false));
    let (seconds, cpu) = rt.block_on(async {
        let channels = 8.min(args.workers.max(1));
        let mut clients = Vec::new();
        for _ in 0..channels {
            clients.push(CoordinatorClient::connect(url.clone()).await?);
        }
        let mut tasks = Vec::new();
        for i in 0..args.workers {
            let mut client = clients[(i % channels) as usize].clone();
            let (merged, leases, stop) = (merged.clone(), leases.clone(), stop.clone());
            let sums = sums.clone();
            tasks.push(tokio::spawn(async move {
                let id = client
                    .join(JoinRequest {
                        protocol_version: PROTOCOL_VERSION,
                        worker_name: format!("load{i}"),
                        threads: 1,
                        estimator_version: tessera_job::ESTIMATOR_VERSION,
                    })
                    .await?
                    .into_inner()
                    .worker_id;
                while !stop.load(Ordering::Relaxed) {
                    // A throughput that buys a few batches a lease, like a small worker.
                    let lease = client
                        .lease(LeaseRequest {
                            worker_id: id.clone(),
                            samples_per_second: 100.0,
                            batches_in_hand: 0,
                        })
                        .await?
                        .into_inner();
                    leases.fetch_add(1, Ordering::Relaxed);
                    // Submit the lease's batches together in one call, as a real worker
                    // sends the batches that finish close together.
                    let batches: Vec<BatchSums> = lease
                        .batches
                        .iter()
                        .map(|b| BatchSums {
                            tile: b.tile,
                            pass: b.pass,
                            sums: sums.for_tile(b.width, b.height),
                            stats: None,
                        })
                        .collect();
                    if batches.is_empty() {
                        continue;
                    }
                    let reply = client
                        .submit(SubmitRequest {
                            worker_id: id.clone(),
                            batches,
                        })
                        .await?
                        .into_inner();
                    let n = reply.merged.iter().filter(|m| **m).count();
                    merged.fetch_add(n as u64, Ordering::Relaxed);
                }
                Ok::<_, tonic::Status>(())
            }));
        }
        tokio::time::sleep(Duration::from_millis(500)).await; // warm up
        let (m0, c0, t0) = (
            merged.load(Ordering::Relaxed),
            cpu_seconds(pid)?,
            Instant::now(),
        );
        let l0 = leases.load(Ordering::Relaxed);
        tokio::time::sleep(Duration::from_secs_f64(args.seconds)).await;
        let (m1, c1, secs) = (
            merged.load(Ordering::Relaxed),
            cpu_seconds(pid)?,
            t0.elapsed().as_secs_f64(),
        );
        let l1 = leases.load(Ordering::Relaxed);
        stop.store(true, Ordering::Relaxed);
        for t in tasks {
            let _ = t.await;
        }
        Ok::<_, anyhow::Error>(((m1 - m0, l1 - l0, secs), c1 - c0))
    })?;
    let _ = coordinator.kill();
    let _ = coordinator.wait();
    let _ = std::fs::remove_file(&out);
    let _ = std::fs::remove_dir_all(tessera_coordinator::default_state_dir(&out));
    let ((results, lease_calls, secs), cpu) = (seconds, cpu);
    println!(
        "coordinator capacity: {} simulated workers, {}x{} tiles (about {} bytes a result), {:.1} s",
        args.workers,
        args.tile,
        args.tile,
        sums.full.len(),
        secs
    );
    println!("merged results/s  {:>10.0}", results as f64 / secs);
    println!("leases/s          {:>10.0}", lease_calls as f64 / secs);
    println!(
        "coordinator CPU   {:>9.0} % of one core ({:.2} CPU-s)",
        cpu / secs * 100.0,
        cpu
    );
    Ok(())
}

/// The encoded sums of one real 1-sample batch of the embedded default scene (the job's batch
/// size), for a full tile
/// and (rendered on demand, once each) for the narrower tiles at the image's edges.
struct RenderedSums {
    full: Vec<u8>,
    tile: u32,
    scene: tessera_render::Scene,
    edges: std::sync::Mutex<std::collections::HashMap<(u32, u32), Vec<u8>>>,
}

impl RenderedSums {
    fn render(scene: &tessera_render::Scene, width: u32, height: u32) -> Vec<u8> {
        let settings = scene.settings;
        let lights = tessera_render::LightSamplers::new(settings.light_sampler, &scene.emitters);
        // From the middle of the image, where the pixels see lit walls.
        let (width, height) = (width.min(scene.width), height.min(scene.height));
        let tile = tessera_job::Tile {
            x: (scene.width - width) / 2,
            y: (scene.height - height) / 2,
            width,
            height,
        };
        let mut stats = tessera_job::PathStats::default();
        let sums =
            tessera_render::render::render_tile(scene, &lights, &settings, &tile, 0..1, &mut stats);
        tessera_job::sums::encode_sums(&sums)
    }

    fn for_tile(&self, width: u32, height: u32) -> Vec<u8> {
        if (width, height) == (self.tile, self.tile) {
            return self.full.clone();
        }
        let mut edges = self.edges.lock().expect("edges lock");
        edges
            .entry((width, height))
            .or_insert_with(|| Self::render(&self.scene, width, height))
            .clone()
    }
}

fn rendered_sums(tile: u32) -> Result<RenderedSums> {
    let scene = crate::local::load_scene(None)?;
    Ok(RenderedSums {
        full: RenderedSums::render(&scene, tile, tile),
        tile,
        scene,
        edges: Default::default(),
    })
}
