//! Helpers shared by the end-to-end and statistical tests.
#![allow(dead_code)]

pub mod reference;

use std::fmt::Write as _;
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
    for (i, p) in film.row_major().iter().enumerate() {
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

/// A UV sphere of radius `r` (`rings` × `segments`), faces counter-clockwise seen from outside
/// (or from inside with `inward`), as OBJ lines after `first` vertices.
pub fn sphere(
    obj: &mut String,
    first: usize,
    r: f32,
    rings: usize,
    segments: usize,
    inward: bool,
    normals: bool,
) -> usize {
    let mut count = 0;
    for i in 0..=rings {
        let theta = std::f32::consts::PI * i as f32 / rings as f32;
        for j in 0..segments {
            let phi = std::f32::consts::TAU * j as f32 / segments as f32;
            let d = [
                theta.sin() * phi.cos(),
                theta.cos(),
                theta.sin() * phi.sin(),
            ];
            writeln!(obj, "v {} {} {}", r * d[0], r * d[1], r * d[2]).unwrap();
            if normals {
                writeln!(obj, "vn {} {} {}", d[0], d[1], d[2]).unwrap();
            }
            count += 1;
        }
    }
    let at = |i: usize, j: usize| first + i * segments + j % segments + 1;
    for i in 0..rings {
        for j in 0..segments {
            let (a, b, c, d) = (at(i, j), at(i, j + 1), at(i + 1, j + 1), at(i + 1, j));
            // (a, b, c) runs counter-clockwise seen from outside on this parametrisation.
            let quad = if inward { [a, d, c, b] } else { [a, b, c, d] };
            if normals {
                writeln!(
                    obj,
                    "f {}",
                    quad.map(|v| format!("{v}//{}", v - first)).join(" ")
                )
                .unwrap();
            } else {
                writeln!(obj, "f {} {} {} {}", quad[0], quad[1], quad[2], quad[3]).unwrap();
            }
        }
    }
    count
}

/// An OpenEXR of `w` × `h` grey texels of radiance `texel(x, y)`.
pub fn exr_map(w: usize, h: usize, texel: impl Fn(usize, usize) -> f32 + Sync) -> Vec<u8> {
    use ::exr::prelude::*;
    let mut out = std::io::Cursor::new(Vec::new());
    let channels = SpecificChannels::rgb(|p: Vec2<usize>| {
        let v = texel(p.x(), p.y());
        (v, v, v)
    });
    Image::from_channels((w, h), channels)
        .write()
        .to_buffered(&mut out)
        .unwrap();
    out.into_inner()
}

/// A scene whose texture's header reads (the coordinator's check passes) but whose pixels do
/// not decode: it fails on every worker.
pub fn scene_failing_on_workers(dir: &std::path::Path) -> String {
    let mut png_bytes = Vec::new();
    let mut encoder = png::Encoder::new(&mut png_bytes, 4, 4);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder
        .write_header()
        .unwrap()
        .write_image_data(&[128; 48])
        .unwrap();
    // The signature and the IHDR chunk (its dimensions) stay; the image data becomes garbage.
    let idat_data = 33 + 8;
    let end = png_bytes.len() - 12 - 4;
    png_bytes[idat_data..end].fill(0xA5);
    let bad = dir.join("bad");
    std::fs::create_dir_all(&bad).unwrap();
    let obj = "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 1 0 1\nv 0 0 1\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n\
               usemtl wood\nf 1/1 4/4 3/3 2/2\nv 0 1 0\nv 1 1 0\nv 1 1 1\nv 0 1 1\nusemtl light\nf 5 6 7 8\n";
    let mtl = "newmtl wood\nmap_Kd wood.png\nnewmtl light\nKe 4 4 4\n";
    let toml = "[camera]\neye = [0.5, 0.5, -2.0]\ntarget = [0.5, 0.3, 0.5]\nup = [0.0, 1.0, 0.0]\nvfov = 60.0\n\
                [film]\nwidth = 8\nheight = 6\n[[mesh]]\nobj = \"m.obj\"\n";
    for (name, bytes) in [
        ("scene.toml", toml.as_bytes()),
        ("m.obj", obj.as_bytes()),
        ("m.mtl", mtl.as_bytes()),
        ("wood.png", &png_bytes),
    ] {
        std::fs::write(bad.join(name), bytes).unwrap();
    }
    bad.join("scene.toml").to_string_lossy().into_owned()
}

/// Per-pixel z statistics of the difference between two films of the same scene:
/// `(a − b) / sqrt(var_a + var_b)` per pixel and channel, skipping zero-variance entries.
pub fn max_abs_z(a: &Film, b: &Film) -> f64 {
    let mut worst = 0.0f64;
    for (pa, pb) in a.row_major().iter().zip(&b.row_major()) {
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
    let n = film.pixel_count() as f64;
    let mut mean = [0.0; 3];
    let mut var = [0.0; 3];
    for p in &film.row_major() {
        let (m, v) = (p.mean(), p.variance_of_mean());
        for c in 0..3 {
            mean[c] += m[c] / n;
            var[c] += v[c] / (n * n);
        }
    }
    (mean, var.map(f64::sqrt))
}

/// A log line of a tessera process started with `--log-format json`: its event name and
/// fields, parsed (lines that are not JSON, e.g. a panic's, are kept as text).
#[derive(Clone, Debug)]
pub enum Line {
    Event(serde_json::Value),
    Text(String),
}

impl Line {
    fn parse(line: String) -> Line {
        match serde_json::from_str::<serde_json::Value>(&line) {
            Ok(v) if v.get("event").is_some() => Line::Event(v),
            _ => Line::Text(line),
        }
    }

    /// The event's fields if it is event `kind`.
    pub fn event(&self, kind: &str) -> Option<&serde_json::Value> {
        match self {
            Line::Event(v) if v["event"] == kind => Some(v),
            _ => None,
        }
    }

    /// The line for a person: the event's message, or the text.
    pub fn message(&self) -> String {
        match self {
            Line::Event(v) => v["message"].as_str().unwrap_or_default().to_string(),
            Line::Text(t) => t.clone(),
        }
    }
}

/// What a process wrote to stderr before it exited.
pub struct Exited {
    pub ok: bool,
    pub lines: Vec<Line>,
}

impl Exited {
    /// The first event `kind`, if any.
    pub fn event(&self, kind: &str) -> Option<&serde_json::Value> {
        self.lines.iter().find_map(|l| l.event(kind))
    }

    /// Every line for a person, joined (for assertion messages and error texts).
    pub fn text(&self) -> String {
        self.lines
            .iter()
            .map(Line::message)
            .collect::<Vec<_>>()
            .join("\n")
    }
}

/// A child process killed and reaped on drop, logging JSON events whose lines are forwarded to
/// a channel.
pub struct Proc {
    pub child: Child,
    lines: mpsc::Receiver<Line>,
}

impl Proc {
    /// `tessera ARGS --log-format json` in `dir`.
    pub fn start(args: &[&str], dir: &Path) -> Proc {
        Proc::start_program(env!("CARGO_BIN_EXE_tessera"), args, dir)
    }

    /// `PROGRAM ARGS --log-format json` in `dir`: tessera run through another program that
    /// execs it (`ip netns exec NS tessera …`).
    pub fn start_program(program: &str, args: &[&str], dir: &Path) -> Proc {
        let mut child = Command::new(program)
            .args(args)
            .args(["--log-format", "json"])
            // Workers' default chunk cache: inside the test's folder, never the user's.
            .env("TESSERA_CACHE", dir.join(".tessera-cache"))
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
                if tx.send(Line::parse(line)).is_err() {
                    break;
                }
            }
        });
        Proc { child, lines }
    }

    /// Wait for event `kind` whose fields satisfy `test`; returns its fields.
    pub fn wait_event_where(
        &self,
        kind: &str,
        test: impl Fn(&serde_json::Value) -> bool,
        timeout: Duration,
    ) -> serde_json::Value {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(line) => {
                    if let Some(v) = line.event(kind).filter(|v| test(v)) {
                        return v.clone();
                    }
                }
                Err(_) => panic!("no event {kind:?} within {timeout:?}"),
            }
        }
    }

    /// Every line up to and including the first event `kind`.
    pub fn lines_until(&self, kind: &str, timeout: Duration) -> Vec<Line> {
        let deadline = Instant::now() + timeout;
        let mut out = Vec::new();
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(line) => {
                    let last = line.event(kind).is_some();
                    out.push(line);
                    if last {
                        return out;
                    }
                }
                Err(_) => panic!("no event {kind:?} within {timeout:?}"),
            }
        }
    }

    /// Every line received so far (those not consumed by an earlier wait).
    pub fn drain(&self) -> Vec<Line> {
        self.lines.try_iter().collect()
    }

    /// Wait for event `kind`; returns its fields.
    pub fn wait_event(&self, kind: &str, timeout: Duration) -> serde_json::Value {
        self.wait_event_where(kind, |_| true, timeout)
    }

    /// Wait for the process to exit; returns its success and remaining stderr.
    pub fn wait(mut self, timeout: Duration) -> Exited {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                std::thread::sleep(Duration::from_millis(50));
                return Exited {
                    ok: status.success(),
                    lines: self.lines.try_iter().collect(),
                };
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

/// Run `tessera ARGS --log-format json` in `dir` to the end.
pub fn run_tessera(dir: &Path, args: &[&str]) -> Exited {
    let out = Command::new(env!("CARGO_BIN_EXE_tessera"))
        .args(args)
        .args(["--log-format", "json"])
        .env("TESSERA_CACHE", dir.join(".tessera-cache"))
        .current_dir(dir)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    Exited {
        ok: out.status.success(),
        lines: String::from_utf8_lossy(&out.stderr)
            .lines()
            .map(|l| Line::parse(l.to_string()))
            .collect(),
    }
}

/// Start a coordinator on 127.0.0.1:0; returns it and its URL.
pub fn coordinator(dir: &Path, extra: &[&str]) -> (Proc, String) {
    let mut args = vec!["coordinator", "--listen", "127.0.0.1:0", "-o", "farm.exr"];
    args.extend_from_slice(extra);
    let c = Proc::start(&args, dir);
    let url = url_of(&c.wait_event("listening", Duration::from_secs(30)));
    (c, url)
}

/// `http://ADDRESS` of a `listening` event.
pub fn url_of(listening: &serde_json::Value) -> String {
    format!("http://{}", listening["address"].as_str().unwrap())
}

pub fn worker(dir: &Path, url: &str, threads: &str) -> Proc {
    Proc::start(&["worker", "--coordinator", url, "--threads", threads], dir)
}

/// A self-signed certificate for `names` and its key, written to `dir/cert.pem` and
/// `dir/key.pem` (the coordinator's `--tls-cert` and `--tls-key`, the workers' `--ca`).
pub fn self_signed_tls(dir: &Path, names: &[&str]) {
    let names = names.iter().map(|n| n.to_string()).collect::<Vec<_>>();
    let cert = rcgen::generate_simple_self_signed(names).unwrap();
    std::fs::write(dir.join("cert.pem"), cert.cert.pem()).unwrap();
    std::fs::write(dir.join("key.pem"), cert.signing_key.serialize_pem()).unwrap();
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
