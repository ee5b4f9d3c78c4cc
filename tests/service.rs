//! The long-lived coordinator, from outside: jobs submitted to one running farm finish in
//! priority order with no worker restarted, the service killed -9 in the middle comes back
//! with its queue and every job ends byte-identical to `tessera render`; the operator's
//! commands (jobs, pause, resume, cancel, priority, fetch, submit --wait).

mod common;

use std::time::{Duration, Instant};

use common::{Proc, TempDir, repo, run_tessera};

/// The state of every job, by id, from `tessera jobs --json`.
fn jobs(dir: &std::path::Path, url: &str) -> serde_json::Value {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_tessera"))
        .args(["jobs", "--json", "--coordinator", url])
        .current_dir(dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn job<'a>(list: &'a serde_json::Value, id: &str) -> &'a serde_json::Value {
    list["jobs"]
        .as_array()
        .unwrap()
        .iter()
        .find(|j| j["id"] == id)
        .unwrap_or_else(|| panic!("job {id} not listed: {list}"))
}

/// `tessera submit ARGS`: the job id it prints.
fn submit(dir: &std::path::Path, url: &str, args: &[&str]) -> String {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_tessera"))
        .arg("submit")
        .args(args)
        .args(["--coordinator", url, "--log-format", "json"])
        .current_dir(dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap().trim().to_string()
}

/// Poll the job list until `test` holds.
fn wait_until(
    dir: &std::path::Path,
    url: &str,
    timeout: Duration,
    what: &str,
    test: impl Fn(&serde_json::Value) -> bool,
) -> serde_json::Value {
    let deadline = Instant::now() + timeout;
    loop {
        let list = jobs(dir, url);
        if test(&list) {
            return list;
        }
        assert!(
            Instant::now() < deadline,
            "{what} within {timeout:?}: {list}"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
}

fn service(dir: &std::path::Path, listen: &str) -> (Proc, String) {
    let p = Proc::start(
        &["coordinator", "--listen", listen, "--state", "state"],
        dir,
    );
    let e = p.wait_event("service.listening", Duration::from_secs(30));
    let url = format!("http://{}", e["address"].as_str().unwrap());
    (p, url)
}

/// `tessera render` of the same scene and settings: the bytes a farm job must end with.
fn reference(dir: &std::path::Path, scene: Option<&str>, spp: &str, out: &str) -> Vec<u8> {
    let mut args = vec!["render"];
    args.extend(scene);
    args.extend(["--spp", spp, "--no-journal", "-o", out]);
    let done = run_tessera(dir, &args);
    assert!(done.ok, "{}", done.text());
    std::fs::read(dir.join(out)).unwrap()
}

#[test]
fn jobs_finish_in_priority_order_and_a_killed_service_resumes_them_byte_identical() {
    let dir = TempDir::new("service-priority");
    let three = repo().join("scenes/three-lights/scene.toml");
    let three = three.to_str().unwrap();
    let (mut coordinator, url) = service(dir.path(), "127.0.0.1:0");
    let worker = Proc::start(
        &[
            "worker",
            "--coordinator",
            &url,
            "--threads",
            "2",
            "--no-cache",
        ],
        dir.path(),
    );
    // The low-priority job first; the high-priority one while it runs.
    let low = submit(dir.path(), &url, &["--spp", "192", "--name", "low"]);
    wait_until(
        dir.path(),
        &url,
        Duration::from_secs(30),
        "the low job starts",
        |l| job(l, &low)["samples_done"].as_u64().unwrap() > 0,
    );
    let high = submit(
        dir.path(),
        &url,
        &[three, "--spp", "96", "--priority", "5", "--name", "high"],
    );
    assert_ne!(low, high);
    // The same job again is the same job, not a second one.
    assert_eq!(
        submit(dir.path(), &url, &[three, "--spp", "96", "--priority", "5"]),
        high
    );
    let list = wait_until(
        dir.path(),
        &url,
        Duration::from_secs(120),
        "the high job is done",
        |l| job(l, &high)["state"] == "done",
    );
    let low_then = job(&list, &low);
    assert_ne!(
        low_then["state"], "done",
        "the high-priority job finished first: {list}"
    );
    assert_eq!(list["jobs"].as_array().unwrap().len(), 2);
    // Kill -9 in the middle of the low job, and start the service again on the same port.
    wait_until(
        dir.path(),
        &url,
        Duration::from_secs(120),
        "the low job is a quarter done",
        |l| {
            let j = job(l, &low);
            j["samples_done"].as_f64().unwrap() > 0.25 * j["samples_total"].as_f64().unwrap()
        },
    );
    let before = job(&jobs(dir.path(), &url), &low)["samples_done"]
        .as_u64()
        .unwrap();
    coordinator.kill();
    let listen = url.trim_start_matches("http://").to_string();
    let (_restarted, url2) = service(dir.path(), &listen);
    assert_eq!(url, url2);
    let list = jobs(dir.path(), &url);
    assert_eq!(job(&list, &high)["state"], "done", "{list}");
    assert!(
        job(&list, &low)["samples_done"].as_u64().unwrap() + 1 >= before / 2,
        "the journal kept the low job's samples: {list}"
    );
    // The same worker process carries on with the restarted service.
    wait_until(
        dir.path(),
        &url,
        Duration::from_secs(240),
        "the low job is done",
        |l| job(l, &low)["state"] == "done",
    );
    assert!(
        worker_alive(&worker),
        "the worker stayed up through both jobs and the restart"
    );
    for (id, scene, spp, name) in [
        (&low, None, "192", "low"),
        (&high, Some(three), "96", "high"),
    ] {
        let fetched = format!("{name}.exr");
        let done = run_tessera(
            dir.path(),
            &["fetch", id.as_str(), "-o", &fetched, "--coordinator", &url],
        );
        assert!(done.ok, "{}", done.text());
        let expected = reference(dir.path(), scene, spp, &format!("{name}-render.exr"));
        assert!(
            std::fs::read(dir.path().join(&fetched)).unwrap() == expected,
            "job {name} is byte-identical to tessera render"
        );
    }
}

fn worker_alive(worker: &Proc) -> bool {
    // `try_wait` needs `&mut`; the pid's /proc entry says the same without it.
    std::path::Path::new(&format!("/proc/{}", worker.child.id())).exists()
        && !std::fs::read_to_string(format!("/proc/{}/stat", worker.child.id()))
            .unwrap_or_default()
            .contains(") Z ")
}

#[test]
fn the_operators_commands_pause_resume_reprioritise_cancel_and_fetch() {
    let dir = TempDir::new("service-commands");
    let (_coordinator, url) = service(dir.path(), "127.0.0.1:0");
    // No worker yet: the job stays queued.
    let id = submit(dir.path(), &url, &["--spp", "512", "--name", "first"]);
    let short = &id[..12];
    let list = jobs(dir.path(), &url);
    assert_eq!(job(&list, &id)["state"], "queued");
    for (cmd, state) in [("pause", "paused"), ("resume", "queued")] {
        let done = run_tessera(dir.path(), &[cmd, short, "--coordinator", &url]);
        assert!(done.ok, "{}", done.text());
        assert_eq!(job(&jobs(dir.path(), &url), &id)["state"], state);
    }
    let done = run_tessera(
        dir.path(),
        &["priority", short, "-3", "--coordinator", &url],
    );
    assert!(done.ok, "{}", done.text());
    assert_eq!(job(&jobs(dir.path(), &url), &id)["priority"], -3);
    // Errors name the job and the fix.
    let unknown = run_tessera(dir.path(), &["cancel", "ffff", "--coordinator", &url]);
    assert!(
        !unknown.ok && unknown.text().contains("no job \"ffff\""),
        "{}",
        unknown.text()
    );
    let nothing = run_tessera(
        dir.path(),
        &["fetch", short, "-o", "x.exr", "--coordinator", &url],
    );
    assert!(
        !nothing.ok && nothing.text().contains("no sample"),
        "{}",
        nothing.text()
    );
    // With a worker it renders; the current image can be fetched while it does.
    let _worker = Proc::start(
        &[
            "worker",
            "--coordinator",
            &url,
            "--threads",
            "1",
            "--no-cache",
        ],
        dir.path(),
    );
    wait_until(
        dir.path(),
        &url,
        Duration::from_secs(60),
        "the job runs",
        |l| job(l, &id)["samples_done"].as_u64().unwrap() > 0,
    );
    let fetched = run_tessera(
        dir.path(),
        &["fetch", short, "-o", "now.exr", "--coordinator", &url],
    );
    assert!(fetched.ok, "{}", fetched.text());
    let stamp = tessera_job::exr::read_stamp(&dir.path().join("now.exr"))
        .unwrap()
        .unwrap();
    assert!(stamp.samples > 0);
    // A file tessera did not write is not replaced.
    std::fs::write(dir.path().join("mine.exr"), b"not an image").unwrap();
    let refused = run_tessera(
        dir.path(),
        &["fetch", short, "-o", "mine.exr", "--coordinator", &url],
    );
    assert!(
        !refused.ok && refused.text().contains("--overwrite"),
        "{}",
        refused.text()
    );
    assert_eq!(
        std::fs::read(dir.path().join("mine.exr")).unwrap(),
        b"not an image"
    );
    // Cancelled: it stops, keeps its image, and cannot be resumed.
    let cancel = run_tessera(dir.path(), &["cancel", short, "--coordinator", &url]);
    assert!(cancel.ok, "{}", cancel.text());
    let list = jobs(dir.path(), &url);
    assert_eq!(job(&list, &id)["state"], "cancelled");
    let again = run_tessera(dir.path(), &["resume", short, "--coordinator", &url]);
    assert!(
        !again.ok && again.text().contains("cancelled already"),
        "{}",
        again.text()
    );
    let kept = run_tessera(
        dir.path(),
        &["fetch", short, "-o", "kept.exr", "--coordinator", &url],
    );
    assert!(kept.ok, "{}", kept.text());
    // A second job, submitted with --wait, comes back as tessera render would write it.
    let wait = run_tessera(
        dir.path(),
        &[
            "submit",
            "--spp",
            "8",
            "--wait",
            "-o",
            "waited.exr",
            "--coordinator",
            &url,
        ],
    );
    assert!(wait.ok, "{}", wait.text());
    assert!(
        std::fs::read(dir.path().join("waited.exr")).unwrap()
            == reference(dir.path(), None, "8", "waited-render.exr")
    );
}

#[test]
fn a_one_job_coordinator_has_no_queue_and_says_so() {
    let dir = TempDir::new("service-one-job");
    let (_c, url) = common::coordinator(dir.path(), &["--spp", "4096"]);
    let out = run_tessera(dir.path(), &["submit", "--coordinator", &url]);
    assert!(
        !out.ok && out.text().contains("serves one job"),
        "{}",
        out.text()
    );
}
