//! Helpers shared by the end-to-end and statistical tests.
#![allow(dead_code)]

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use tessera_job::{Film, RenderSettings};
use tessera_render::Scene;
use tessera_render::render::render_film;

/// A folder under the system's temporary folder, removed on drop.
pub struct TempDir(pub PathBuf);

impl TempDir {
    pub fn new(tag: &str) -> TempDir {
        use std::sync::atomic::{AtomicU32, Ordering};
        static COUNTER: AtomicU32 = AtomicU32::new(0);
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let dir =
            std::env::temp_dir().join(format!("tessera-test-{tag}-{}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }

    pub fn path(&self) -> &Path {
        &self.0
    }

    /// Write `files` (relative path, contents) into the folder; returns the first one's path.
    pub fn write(&self, files: &[(&str, &str)]) -> PathBuf {
        for (name, text) in files {
            let p = self.0.join(name);
            if let Some(parent) = p.parent() {
                std::fs::create_dir_all(parent).unwrap();
            }
            std::fs::write(p, text).unwrap();
        }
        self.0.join(files[0].0)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The repository's root.
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn load(path: &Path) -> Scene {
    Scene::load(&tessera_scene::bundle::read(path).unwrap()).unwrap()
}

/// Render samples [0, spp) of every pixel with `settings` on the global rayon pool.
pub fn render(scene: &Scene, settings: &RenderSettings) -> Film {
    let (film, stats) = render_film(scene, settings, 0..settings.spp, 16, &|_| {});
    assert_eq!(stats.non_finite, 0, "non-finite samples");
    assert_all_finite(&film);
    film
}

pub fn assert_all_finite(film: &Film) {
    for (i, p) in film.pixels.iter().enumerate() {
        let m = p.mean();
        let v = p.variance_of_mean();
        assert!(
            m.iter().chain(&v).all(|x| x.is_finite()),
            "pixel {i} is not finite: {m:?} {v:?}"
        );
    }
}

/// The furnace scene's closed sphere seen from inside (faces counter-clockwise seen from the
/// centre), of albedo `rho` and emitted radiance `le` everywhere. A sphere, not a box: on a
/// sphere `cosθ cosθ_r / |pr|²` is nearly constant, while a box's edges put emitter points
/// arbitrarily close to shading points, a 1/d² tail of infinite variance under area sampling
/// that makes sample-variance standard errors meaningless.
pub fn furnace(dir: &TempDir, rho: f32, le: f32) -> PathBuf {
    let obj = std::fs::read_to_string(repo().join("scenes/furnace/furnace.obj")).unwrap();
    let mtl = format!("newmtl furnace\nKd {rho} {rho} {rho}\nKe {le} {le} {le}\n");
    let toml = "[camera]\neye = [0.1, -0.2, 0.05]\ntarget = [1.0, 0.3, 0.6]\nup = [0.0, 1.0, 0.0]\nvfov = 90.0\n\
                [film]\nwidth = 8\nheight = 8\n[[mesh]]\nobj = \"furnace.obj\"\n";
    dir.write(&[
        ("scene.toml", toml),
        ("furnace.obj", &obj),
        ("furnace.mtl", &mtl),
    ])
}

/// Per-pixel z statistics of the difference between two films of the same scene:
/// `(a − b) / sqrt(var_a + var_b)` per pixel and channel, skipping zero-variance entries.
pub fn max_abs_z(a: &Film, b: &Film) -> f64 {
    let mut worst = 0.0f64;
    for (pa, pb) in a.pixels.iter().zip(&b.pixels) {
        let (ma, mb, va, vb) = (
            pa.mean(),
            pb.mean(),
            pa.variance_of_mean(),
            pb.variance_of_mean(),
        );
        for c in 0..3 {
            let v = va[c] + vb[c];
            if v > 0.0 {
                worst = worst.max(((ma[c] - mb[c]) / v.sqrt()).abs());
            } else {
                assert_eq!(
                    ma[c], mb[c],
                    "zero variance on both sides but different means"
                );
            }
        }
    }
    worst
}

/// Image mean per channel and its standard error (pixels are independent estimates).
pub fn image_mean(film: &Film) -> ([f64; 3], [f64; 3]) {
    let n = film.pixels.len() as f64;
    let mut mean = [0.0; 3];
    let mut var = [0.0; 3];
    for p in &film.pixels {
        let (m, v) = (p.mean(), p.variance_of_mean());
        for c in 0..3 {
            mean[c] += m[c] / n;
            var[c] += v[c] / (n * n);
        }
    }
    (mean, var.map(f64::sqrt))
}

/// A child process killed and reaped on drop, with its stderr lines forwarded to a channel.
pub struct Proc {
    pub child: Child,
    lines: mpsc::Receiver<String>,
}

impl Proc {
    pub fn start(args: &[&str], dir: &Path) -> Proc {
        let mut child = Command::new(env!("CARGO_BIN_EXE_tessera"))
            .args(args)
            .current_dir(dir)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let stderr = child.stderr.take().unwrap();
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Proc { child, lines }
    }

    /// Wait for a stderr line containing `needle`; returns it.
    pub fn wait_for(&self, needle: &str, timeout: Duration) -> String {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(line) if line.contains(needle) => return line,
                Ok(_) => {}
                Err(_) => panic!("no line containing {needle:?} within {timeout:?}"),
            }
        }
    }

    /// Wait for the process to exit; returns its success and remaining stderr.
    pub fn wait(mut self, timeout: Duration) -> (bool, String) {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                std::thread::sleep(Duration::from_millis(50));
                let rest: Vec<String> = self.lines.try_iter().collect();
                return (status.success(), rest.join("\n"));
            }
            assert!(
                Instant::now() < deadline,
                "process did not exit within {timeout:?}"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.kill();
    }
}

/// Start a coordinator on 127.0.0.1:0; returns it and its URL.
pub fn coordinator(dir: &Path, extra: &[&str]) -> (Proc, String) {
    let mut args = vec!["coordinator", "--listen", "127.0.0.1:0", "-o", "farm.exr"];
    args.extend_from_slice(extra);
    let c = Proc::start(&args, dir);
    let line = c.wait_for("coordinator listening on ", Duration::from_secs(30));
    let addr = line
        .split("listening on ")
        .nth(1)
        .unwrap()
        .split(':')
        .take(2)
        .collect::<Vec<_>>()
        .join(":");
    (c, format!("http://{addr}"))
}

pub fn worker(dir: &Path, url: &str, threads: &str) -> Proc {
    Proc::start(&["worker", "--coordinator", url, "--threads", threads], dir)
}

/// `tessera render` of the same job, for the bytes to compare with.
pub fn reference_render(dir: &Path, spp: &str) -> Vec<u8> {
    let status = Command::new(env!("CARGO_BIN_EXE_tessera"))
        .args(["render", "--fresh", "--spp", spp, "-o", "single.exr"])
        .current_dir(dir)
        .stderr(Stdio::null())
        .status()
        .unwrap();
    assert!(status.success());
    std::fs::read(dir.join("single.exr")).unwrap()
}
