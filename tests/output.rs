//! The output file is safe: checked before anything renders, locked while a job writes it,
//! never replacing an image the job did not write, a PNG preview when asked by name, and a
//! default name that differs between scenes in one folder.

mod common;

use std::path::Path;
use std::time::{Duration, Instant};

use common::*;

const OBJ: &str = "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 1 0 1\nv 0 0 1\nusemtl white\nf 1 4 3 2\n\
                   v 0 1 0\nv 1 1 0\nv 1 1 1\nv 0 1 1\nusemtl light\nf 5 6 7 8\n";
const MTL: &str = "newmtl white\nKd 0.5 0.5 0.5\nnewmtl light\nKd 0 0 0\nKe 4 4 4\n";
const TOML: &str = "[camera]\neye = [0.5, 0.5, -2.0]\ntarget = [0.5, 0.3, 0.5]\nup = [0.0, 1.0, 0.0]\nvfov = 60.0\n\
                    [film]\nwidth = 8\nheight = 6\n[render]\nspp = 2\n[[mesh]]\nobj = \"m.obj\"\n";

/// A small scene in `dir/name/scene.toml`; returns the scene file.
fn scene_in(dir: &Path, name: &str) -> String {
    let folder = dir.join(name);
    std::fs::create_dir_all(&folder).unwrap();
    for (file, text) in [("scene.toml", TOML), ("m.obj", OBJ), ("m.mtl", MTL)] {
        std::fs::write(folder.join(file), text).unwrap();
    }
    format!("{name}/scene.toml")
}

fn render(dir: &Path, args: &[&str]) -> Exited {
    let mut all = vec!["render"];
    all.extend_from_slice(args);
    run_tessera(dir, &all)
}

#[test]
fn scenes_in_different_folders_get_different_default_outputs() {
    let dir = TempDir::new("names");
    for name in ["kitchen", "garden"] {
        let scene = scene_in(dir.path(), name);
        let r = render(dir.path(), &[&scene]);
        assert!(r.ok, "{}", r.text());
    }
    for name in ["kitchen.exr", "garden.exr"] {
        assert!(dir.path().join(name).exists(), "{name}");
    }
    assert!(!dir.path().join("scene.exr").exists());
}

#[test]
fn an_image_the_job_did_not_write_is_never_replaced() {
    let dir = TempDir::new("foreign");
    let scene = scene_in(dir.path(), "s");
    // A file of the user's, and then an image of other settings.
    std::fs::write(dir.path().join("mine.exr"), b"my notes").unwrap();
    let r = render(dir.path(), &[&scene, "-o", "mine.exr"]);
    assert!(
        !r.ok && r.text().contains("is not an OpenEXR image"),
        "{}",
        r.text()
    );
    assert!(r.text().contains("--overwrite"), "{}", r.text());
    assert!(
        r.event("job.finished").is_none(),
        "refused before rendering"
    );
    assert_eq!(
        std::fs::read(dir.path().join("mine.exr")).unwrap(),
        b"my notes"
    );

    let r = render(dir.path(), &[&scene, "--seed", "7", "-o", "other.exr"]);
    assert!(r.ok, "{}", r.text());
    let before = std::fs::read(dir.path().join("other.exr")).unwrap();
    let r = render(dir.path(), &[&scene, "-o", "other.exr"]);
    assert!(
        !r.ok && r.text().contains("holds another image"),
        "{}",
        r.text()
    );
    // --fresh starts a job over; it does not license replacing another image.
    let r = render(dir.path(), &[&scene, "--fresh", "-o", "other.exr"]);
    assert!(!r.ok, "{}", r.text());
    assert_eq!(std::fs::read(dir.path().join("other.exr")).unwrap(), before);

    let r = render(dir.path(), &[&scene, "--overwrite", "-o", "other.exr"]);
    assert!(r.ok, "{}", r.text());
    assert_ne!(std::fs::read(dir.path().join("other.exr")).unwrap(), before);
    // The same command again: this image, finished: nothing to do, nothing touched.
    let r = render(dir.path(), &[&scene, "-o", "other.exr"]);
    assert!(
        r.ok && r.event("job.already_complete").is_some(),
        "{}",
        r.text()
    );
}

#[test]
fn unwritable_outputs_are_refused_before_rendering() {
    let dir = TempDir::new("paths");
    let scene = scene_in(dir.path(), "s");
    std::fs::create_dir(dir.path().join("folder.exr")).unwrap();
    for (output, says) in [
        ("folder.exr", "is a folder"),
        ("no/such/out.exr", "does not exist"),
        ("out.jpg", "tessera writes OpenEXR"),
        ("out", "tessera writes OpenEXR"),
    ] {
        let r = render(dir.path(), &[&scene, "-o", output]);
        assert!(!r.ok && r.text().contains(says), "{output}: {}", r.text());
        assert!(r.event("job.finished").is_none(), "{output}: rendered");
    }
}

#[test]
fn a_png_output_is_a_preview_beside_the_exr() {
    let dir = TempDir::new("png");
    let scene = scene_in(dir.path(), "s");
    let r = render(dir.path(), &[&scene, "-o", "look.png"]);
    assert!(r.ok, "{}", r.text());
    let exr = tessera_job::exr::read_rgb(&dir.path().join("look.exr")).unwrap();
    let decoder = png::Decoder::new(std::io::BufReader::new(
        std::fs::File::open(dir.path().join("look.png")).unwrap(),
    ));
    let mut reader = decoder.read_info().unwrap();
    let mut rgb = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut rgb).unwrap();
    assert_eq!((info.width, info.height), (8, 6));
    assert_eq!(info.color_type, png::ColorType::Rgb);
    // Each pixel is the EXR's mean, clamped and sRGB-encoded.
    for (i, m) in exr.rgb.iter().enumerate() {
        for c in 0..3 {
            let expected = tessera_job::preview::srgb8(m[c] as f64);
            let got = rgb[i * 3 + c];
            assert!(
                got.abs_diff(expected) <= 1,
                "pixel {i}: {got} vs {expected}"
            );
        }
    }
}

/// Wait (at most 30 s) for `path` to appear.
fn wait_for(path: &Path, or_else: &str) {
    let deadline = Instant::now() + Duration::from_secs(30);
    while !path.exists() {
        assert!(Instant::now() < deadline, "{or_else}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_second_run_of_one_output_is_refused_while_the_first_runs() {
    let dir = TempDir::new("lock");
    // Long enough to be running when the second starts; killed at the end of the test.
    let mut first = Proc::start(&["render", "--spp", "100000", "-o", "busy.exr"], dir.path());
    let lock = dir.path().join("busy.exr.lock");
    wait_for(&lock, "the first render never locked its output");
    // Its journal folder tells git to leave it alone.
    let ignore = dir.path().join("busy.exr.tessera/.gitignore");
    wait_for(&ignore, "no .gitignore in the journal folder");
    assert_eq!(
        std::fs::read_to_string(&ignore).unwrap().lines().last(),
        Some("*")
    );
    let second = render(dir.path(), &["--spp", "100000", "-o", "busy.exr"]);
    assert!(!second.ok, "{}", second.text());
    assert!(
        second.text().contains("is rendering busy.exr") && second.text().contains("pid"),
        "{}",
        second.text()
    );
    // Another output in the same folder is free.
    let other = render(dir.path(), &["--spp", "1", "-o", "free.exr"]);
    assert!(other.ok, "{}", other.text());
    // A killed holder's lock is released by the kernel: the next run proceeds (and resumes).
    first.kill();
    let after = render(dir.path(), &["--spp", "1", "--fresh", "-o", "busy.exr"]);
    assert!(after.ok, "{}", after.text());
    assert!(!lock.exists(), "the lock file is removed at the end");
}
