//! Resuming interrupted renders: a seeded chaos loop of SIGKILLs, more samples later, a changed
//! scene refused, a damaged journal detected. Real processes on 127.0.0.1, always reaped.

mod common;

use std::process::Command;
use std::time::Duration;

use common::*;

/// Copy the Cornell box scene into `dir` (so a test may edit it).
fn cornell_in(dir: &TempDir) -> std::path::PathBuf {
    let root = repo().join("scenes/cornell-box");
    let files: Vec<(String, String)> = ["scene.toml", "cornell-box.obj", "cornell-box.mtl"]
        .iter()
        .map(|f| {
            (
                f.to_string(),
                std::fs::read_to_string(root.join(f)).unwrap(),
            )
        })
        .collect();
    let refs: Vec<(&str, &str)> = files
        .iter()
        .map(|(a, b)| (a.as_str(), b.as_str()))
        .collect();
    dir.write(&refs)
}

/// `tessera render ARGS` in `dir`: its success and its log for a person.
fn render(dir: &std::path::Path, args: &[&str]) -> (bool, String) {
    let r = render_events(dir, args);
    (r.ok, r.text())
}

fn render_events(dir: &std::path::Path, args: &[&str]) -> Exited {
    let mut all = vec!["render"];
    all.extend_from_slice(args);
    run_tessera(dir, &all)
}

/// A small deterministic generator for the chaos schedule.
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

#[test]
fn chaos_kills_change_no_byte() {
    let dir = TempDir::new("chaos");
    let job = ["--spp", "192", "--checkpoint-secs", "1"];
    let (mut c, url) = coordinator(dir.path(), &job);
    let port = url.rsplit(':').next().unwrap().to_string();
    let listen = format!("127.0.0.1:{port}");
    let mut workers = vec![worker(dir.path(), &url, "1"), worker(dir.path(), &url, "1")];
    let mut rng = Lcg(20261214);
    let mut kills = (0, 0);
    // Batches each restarted coordinator found in the journal.
    let mut resumed = Vec::new();
    for _ in 0..5 {
        std::thread::sleep(Duration::from_secs_f64(0.4 + 1.2 * rng.next()));
        if rng.next() < 0.5 {
            // SIGKILL the coordinator and start it again on the same port: the workers, left
            // running, reconnect by themselves.
            c.kill();
            kills.0 += 1;
            let mut args = vec!["coordinator", "--listen", &listen, "-o", "farm.exr"];
            args.extend_from_slice(&job);
            c = Proc::start(&args, dir.path());
            let started = c.lines_until("listening", Duration::from_secs(30));
            resumed.push(
                started
                    .iter()
                    .find_map(|l| l.event("resumed"))
                    .map_or(0, |e| e["batches"].as_u64().unwrap()),
            );
        } else {
            let i = (rng.next() * workers.len() as f64) as usize;
            workers[i].kill();
            kills.1 += 1;
            workers[i] = worker(dir.path(), &url, "1");
        }
    }
    let done = c.wait(Duration::from_secs(180));
    assert!(done.ok, "the coordinator failed: {}", done.text());
    // Workers told that the job is done exit; one that was reconnecting when the coordinator
    // finished keeps retrying (as a farm worker should) and is reaped here.
    drop(workers);
    // The schedule killed both kinds of process, and a restarted coordinator carried on from
    // batches its journal held.
    assert!(kills.0 > 0 && kills.1 > 0, "kills {kills:?}");
    assert!(
        resumed.iter().any(|&b| b > 0),
        "no restart resumed merged batches: {resumed:?}"
    );
    let farm = std::fs::read(dir.path().join("farm.exr")).unwrap();
    assert_eq!(
        farm,
        reference_render(dir.path(), "192"),
        "after {kills:?} kills (coordinator, workers)"
    );
}

#[test]
fn more_samples_later_equal_rendering_them_in_one_go() {
    let dir = TempDir::new("morespp");
    let scene = cornell_in(&dir);
    let scene = scene.to_str().unwrap();
    // Without --keep-journal the finished job's journal is removed: more samples are refused
    // (they would start from nothing), and the same command again has nothing to do.
    let (ok, log) = render(dir.path(), &[scene, "--spp", "64", "-o", "grow.exr"]);
    assert!(ok, "{log}");
    assert!(!dir.path().join("grow.exr.tessera").exists());
    let (ok, log) = render(dir.path(), &[scene, "--spp", "256", "-o", "grow.exr"]);
    assert!(!ok && log.contains("--keep-journal"), "{log}");
    let again = render_events(dir.path(), &[scene, "--spp", "64", "-o", "grow.exr"]);
    assert!(
        again.ok && again.event("job.already_complete").is_some(),
        "{}",
        again.text()
    );
    // With it, the same image grows.
    let (ok, log) = render(
        dir.path(),
        &[
            scene,
            "--spp",
            "64",
            "--fresh",
            "--keep-journal",
            "-o",
            "grow.exr",
        ],
    );
    assert!(ok, "{log}");
    let grown = render_events(
        dir.path(),
        &[scene, "--spp", "256", "--keep-journal", "-o", "grow.exr"],
    );
    assert!(grown.ok, "{}", grown.text());
    assert_eq!(
        grown.event("job.finished").unwrap()["resumed_batches"],
        256,
        "only the new batches render: {}",
        grown.text()
    );
    let (ok, log) = render(dir.path(), &[scene, "--spp", "256", "-o", "direct.exr"]);
    assert!(ok, "{log}");
    assert_eq!(
        std::fs::read(dir.path().join("grow.exr")).unwrap(),
        std::fs::read(dir.path().join("direct.exr")).unwrap()
    );
    // Fewer samples than the journal holds: refused, saying how many it holds.
    let (ok, log) = render(dir.path(), &[scene, "--spp", "32", "-o", "grow.exr"]);
    assert!(
        !ok && log.contains("already holds samples up to 256"),
        "{log}"
    );
}

#[test]
fn an_edited_scene_or_setting_is_refused() {
    let dir = TempDir::new("edited");
    let scene = cornell_in(&dir);
    let s = scene.to_str().unwrap();
    // The journal kept: the edits below are checked against it.
    let (ok, log) = render(
        dir.path(),
        &[s, "--spp", "4", "--keep-journal", "-o", "out.exr"],
    );
    assert!(ok, "{log}");
    let mtl = dir.path().join("cornell-box.mtl");
    let text = std::fs::read_to_string(&mtl)
        .unwrap()
        .replace("Kd 0.725 0.71 0.68", "Kd 0.7 0.7 0.7");
    std::fs::write(&mtl, text).unwrap();
    let (ok, log) = render(dir.path(), &[s, "--spp", "8", "-o", "out.exr"]);
    assert!(!ok, "{log}");
    assert!(
        log.contains("belongs to another job") && log.contains("scene bundle"),
        "{log}"
    );
    assert!(!log.contains("panicked"));
    let (ok, log) = render(
        dir.path(),
        &[
            s,
            "--spp",
            "8",
            "--light-sampler",
            "uniform",
            "-o",
            "out.exr",
        ],
    );
    assert!(
        !ok && log.contains("light_sampler: power (journal) → uniform (now)"),
        "{log}"
    );
    // --fresh starts the job over, but the image there is the old scene's: replacing it
    // takes --overwrite.
    let (ok, log) = render(dir.path(), &[s, "--spp", "8", "--fresh", "-o", "out.exr"]);
    assert!(
        !ok && log.contains("holds another image") && log.contains("--overwrite"),
        "{log}"
    );
    let (ok, log) = render(
        dir.path(),
        &[s, "--spp", "8", "--fresh", "--overwrite", "-o", "out.exr"],
    );
    assert!(ok, "--fresh --overwrite starts over: {log}");
}

/// Run a coordinator until the journal holds a few batch records, then SIGKILL it.
fn interrupted_journal(dir: &TempDir) -> std::path::PathBuf {
    let (mut c, url) = coordinator(dir.path(), &["--spp", "64", "--checkpoint-secs", "0"]);
    let w = worker(dir.path(), &url, "1");
    let journal = dir.path().join("farm.exr.tessera/journal");
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    while std::fs::metadata(&journal).map_or(0, |m| m.len()) < 2_000_000 {
        assert!(
            std::time::Instant::now() < deadline,
            "the journal did not grow"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    c.kill();
    drop(w);
    journal
}

#[test]
fn a_truncated_journal_recovers_and_a_flipped_byte_is_an_error() {
    let dir = TempDir::new("damaged");
    let journal = interrupted_journal(&dir);
    let bytes = std::fs::read(&journal).unwrap();
    // A byte flipped in the middle: a clear error naming the offset, nothing rendered.
    let mut flipped = bytes.clone();
    flipped[bytes.len() / 2] ^= 0x04;
    std::fs::write(&journal, &flipped).unwrap();
    let c = Proc::start(
        &[
            "coordinator",
            "--listen",
            "127.0.0.1:0",
            "-o",
            "farm.exr",
            "--spp",
            "64",
        ],
        dir.path(),
    );
    let exited = c.wait(Duration::from_secs(30));
    let (ok, log) = (exited.ok, exited.text());
    assert!(!ok, "a damaged journal must not be used: {log}");
    assert!(
        log.contains("checksum mismatch") || log.contains("bad magic"),
        "{log}"
    );
    assert!(log.contains("byte "), "the error names the offset: {log}");

    // Truncated mid-record (a torn write): recovered to the last whole record, with a warning;
    // the finished image equals an uninterrupted render.
    std::fs::write(&journal, &bytes[..bytes.len() - 1000]).unwrap();
    let c = Proc::start(
        &[
            "coordinator",
            "--listen",
            "127.0.0.1:0",
            "-o",
            "farm.exr",
            "--spp",
            "64",
        ],
        dir.path(),
    );
    let started = c.lines_until("listening", Duration::from_secs(30));
    assert!(
        started
            .iter()
            .any(|l| l.event("journal.repaired").is_some()),
        "the torn record is reported"
    );
    let url = url_of(started.last().unwrap().event("listening").unwrap());
    let w = worker(dir.path(), &url, "2");
    let done = c.wait(Duration::from_secs(120));
    assert!(done.ok, "{}", done.text());
    let _ = w.wait(Duration::from_secs(30));
    assert_eq!(
        std::fs::read(dir.path().join("farm.exr")).unwrap(),
        reference_render(dir.path(), "64")
    );
}

#[test]
fn an_unwritable_state_folder_is_reported_at_start() {
    let dir = TempDir::new("readonly");
    std::fs::write(dir.path().join("blocker"), "a file, not a folder").unwrap();
    let (ok, log) = render(
        dir.path(),
        &["--spp", "2", "--state", "blocker/state", "-o", "x.exr"],
    );
    assert!(!ok, "{log}");
    assert!(log.contains("state folder blocker/state"), "{log}");
    assert!(!dir.path().join("x.exr").exists());
}

#[test]
fn sigterm_writes_the_current_image_and_the_same_command_resumes() {
    let dir = TempDir::new("sigterm");
    let r = Proc::start(
        &["render", "--spp", "256", "-o", "t.exr", "--threads", "1"],
        dir.path(),
    );
    // Wait until some batches are merged (the journal grows), then interrupt.
    let journal = dir.path().join("t.exr.tessera/journal");
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    while std::fs::metadata(&journal).map_or(0, |m| m.len()) < 1_000_000 {
        assert!(
            std::time::Instant::now() < deadline,
            "the render did not start"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let pid = r.child.id().to_string();
    assert!(
        Command::new("kill")
            .args(["-TERM", &pid])
            .status()
            .unwrap()
            .success()
    );
    let stopped = r.wait(Duration::from_secs(30));
    assert!(!stopped.ok, "an interrupted render exits non-zero");
    assert!(stopped.event("job.stopped").is_some(), "{}", stopped.text());
    let partial = tessera_job::exr::read_rgb(&dir.path().join("t.exr")).unwrap();
    let counts = partial.samples.unwrap();
    assert!(
        counts.iter().any(|&n| n > 0) && counts.iter().any(|&n| n < 256),
        "a partial image with its sample counts"
    );
    let resumed = render_events(dir.path(), &["--spp", "256", "-o", "t.exr"]);
    assert!(
        resumed.ok
            && resumed.event("job.finished").unwrap()["resumed_batches"]
                .as_u64()
                .unwrap()
                > 0,
        "{}",
        resumed.text()
    );
    assert_eq!(
        std::fs::read(dir.path().join("t.exr")).unwrap(),
        reference_render(dir.path(), "256")
    );
}
