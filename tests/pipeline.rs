//! `una pipeline`, the README's main job, at a reduced scale (one
//! demonstration per driver, 400 training steps, two test episodes a row):
//! every stage runs and leaves its results, the comparison holds every row
//! under every noise setting, its figures show both methods (checked by
//! their pixels), a rerun skips every stage and prints the same
//! table, a training stopped early and resumed gives the numbers of one run
//! in one go, a folder that holds another study or an unreadable
//! checkpoint is refused with everything in it kept, a second pipeline in
//! the same folder meanwhile is refused, and Ctrl-C in the training stage
//! stops with a checkpoint and says how to go on.
#![allow(clippy::expect_used, clippy::unwrap_used)] // test code: a failed expect is a failed test

mod common;
use common::una;

use std::path::Path;
use std::process::{Command, Output};

fn pipeline(out: &str, steps: &str, extra: &[&str], cwd: &Path) -> Output {
    let mut args =
        vec!["pipeline", "--out", out, "--steps", steps, "--learning-starts", "200", "--demos-per-driver", "1", "--eval-episodes", "2"];
    args.extend_from_slice(extra);
    una(&args, cwd)
}

fn ok(o: &Output) -> String {
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "una pipeline failed: {err}");
    err
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&read(p)).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn the_pipeline_runs_every_stage_then_skips_them_resumes_to_the_same_numbers_and_keeps_what_it_refuses() {
    let dir = tempfile::tempdir().expect("temp dir");
    let cwd = dir.path();

    // In one go.
    let first = pipeline("a", "400", &[], cwd);
    let log = ok(&first);
    for stage in [
        "una record",
        "una fit-human",
        "una train --method una-sac",
        "una train --method sac",
        "una eval --run a/runs/una-sac",
        "una eval --run a/runs/sac",
    ] {
        assert!(log.contains(&format!("$ {stage}")), "stage '{stage}' did not run:\n{log}");
    }
    let a = cwd.join("a");
    let table = read(&a.join("comparison.md"));
    for noise in ["none", "HN", "AN", "HAN"] {
        for row in ["una-sac", "human-only", "ai-only (una-sac)", "sac"] {
            let n = table.lines().filter(|l| l.starts_with(&format!("| {row} | {noise} |"))).count();
            assert_eq!(n, 1, "row '{row}' under {noise}: {n} times in\n{table}");
        }
    }
    assert_eq!(table.lines().filter(|l| l.starts_with("| ")).count(), 1 + 16, "a header and 16 rows:\n{table}");
    assert!(a.join("models/human/meta.json").is_file());
    for m in ["una-sac", "sac"] {
        assert!(a.join("runs").join(m).join("config.json").is_file(), "{m}'s run configuration");
        let e = json(&a.join("eval").join(m).join("eval.json"));
        assert_eq!(e["step"].as_u64(), Some(400), "{m} was evaluated at its last step");
        assert_eq!(e["spec"]["episodes"].as_u64(), Some(2));
    }
    // The figures of the two runs, checked by their pixels: the training
    // curves and the heatmaps show both methods, Fig. 6 UNA-SAC's σ_h.
    for (name, series) in
        [("fig4-training", 1), ("fig6-uncertainty", 2), ("fig7-success", 0), ("fig8-return", 2), ("fig9-survival-smoothness", 1)]
    {
        common::check_figure(&a.join("figures").join(format!("{name}.png")), series);
        assert!(a.join("figures").join(format!("{name}.svg")).is_file(), "{name}.svg");
    }
    let printed = String::from_utf8_lossy(&first.stdout);
    assert!(printed.contains("figures: a/figures/fig4-training.png, "), "{printed}");
    let settings = json(&a.join("pipeline.json"));
    assert_eq!(settings["seed"].as_u64(), Some(1));
    assert_eq!(settings["steps"].as_u64(), Some(400));

    // Again: nothing to do, the same table.
    let log = ok(&pipeline("a", "400", &[], cwd));
    assert!(!log.contains("$ una "), "a finished pipeline ran a stage again:\n{log}");
    for done in [
        "already recorded",
        "already fitted",
        "una-sac: already trained",
        "sac: already trained",
        "una-sac: already evaluated",
        "sac: already evaluated",
    ] {
        assert!(log.contains(done), "'{done}' missing:\n{log}");
    }
    assert_eq!(read(&a.join("comparison.md")), table, "a rerun changed the comparison");

    // The demonstrations removed: recorded again (the same ones, from the
    // seed), and nothing else.
    std::fs::remove_dir_all(a.join("demos")).expect("remove demos");
    let log = ok(&pipeline("a", "400", &[], cwd));
    assert_eq!(log.matches("$ una ").count(), 1, "only the recording runs again:\n{log}");
    assert!(log.contains("$ una record") && log.contains("already fitted"), "{log}");
    assert!(a.join("demos/meta/info.json").is_file());
    assert_eq!(read(&a.join("comparison.md")), table);

    // Stopped at 300 steps, then resumed to 400: the same numbers.
    ok(&pipeline("b", "300", &[], cwd));
    let log = ok(&pipeline("b", "400", &[], cwd));
    assert_eq!(log.matches("--resume").count(), 2, "both trainings resume:\n{log}");
    assert!(log.contains("$ una eval --run b/runs/una-sac"), "the stale evaluation was redone:\n{log}");
    assert_eq!(read(&cwd.join("b/comparison.md")), table, "resumed training differs from one in one go");

    // Another study in the same folder: refused, nothing touched.
    let o = pipeline("a", "400", &["--seed", "2"], cwd);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("--seed 1, not 2") && err.contains("pipeline.json"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
    assert_eq!(json(&a.join("pipeline.json"))["seed"].as_u64(), Some(1));
    assert_eq!(read(&a.join("comparison.md")), table);

    // An unreadable checkpoint: refused, the run kept as it was.
    let meta = a.join("runs/una-sac/checkpoint/meta.json");
    std::fs::write(&meta, b"{ truncated").expect("write");
    let o = pipeline("a", "500", &[], cwd);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("meta.json") && err.contains("to train it afresh"), "{err}");
    assert!(a.join("runs/una-sac/metrics.csv").is_file(), "the run's metrics were removed");
    assert_eq!(read(&meta), "{ truncated", "the checkpoint was touched");
}

#[test]
fn the_pipeline_on_a_given_dataset_fits_and_trains_on_it_and_leaves_it_as_it_was() {
    let dir = tempfile::tempdir().expect("temp dir");
    let cwd = dir.path();
    // Drivers' own recordings: here the shipped sample, copied.
    let sample = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/demos-sample");
    let status = Command::new("cp").arg("-r").arg(&sample).arg(cwd.join("mine")).status().expect("cp");
    assert!(status.success());
    let before = common::file_bytes(&cwd.join("mine"));
    let args = ["pipeline", "--out", "p", "--demos", "mine", "--steps", "300", "--learning-starts", "200", "--eval-episodes", "1"];
    let log = ok(&una(&args, cwd));
    assert!(!log.contains("$ una record") && log.contains("demonstrations: mine (--demos"), "{log}");
    assert!(log.contains("$ una fit-human --demos mine") && log.contains("--demos mine --corrections scripted:steady"), "{log}");
    assert!(!cwd.join("p/demos").exists(), "the scripted drivers were recorded");
    assert!(cwd.join("p/comparison.md").is_file() && cwd.join("p/figures/fig4-training.png").is_file());
    let meta = json(&cwd.join("p/models/human/meta.json"));
    assert_eq!(meta["drivers"].as_array().map(Vec::len), Some(5), "fitted on the sample's five drivers: {meta}");
    assert_eq!(common::file_bytes(&cwd.join("mine")), before, "the given dataset changed");
    // The same study again finds everything done; the scripted drivers'
    // recording instead is another study there.
    let log = ok(&una(&args, cwd));
    assert!(!log.contains("$ una "), "{log}");
    let o = una(&["pipeline", "--out", "p", "--steps", "300", "--learning-starts", "200", "--eval-episodes", "1"], cwd);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--demos"), "{o:?}");
    assert_clean_one_line(&o);
    // Drivers record more into the dataset: the study's human model was
    // fitted on what it held then, so the same command is another study.
    let study = common::file_bytes(&cwd.join("p"));
    ok(&una(&["record", "--headless", "--drivers", "steady", "--scenario", "t1-straight", "--episodes", "1", "--out", "mine"], cwd));
    let o = una(&args, cwd);
    assert_clean_one_line(&o);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("as it was then (") && err.contains("as it is now ("), "{err}");
    let lock = cwd.join("p/.lock");
    let same = |a: &std::collections::BTreeMap<std::path::PathBuf, Vec<u8>>,
                b: &std::collections::BTreeMap<std::path::PathBuf, Vec<u8>>| {
        a.iter().filter(|(p, _)| **p != lock).eq(b.iter().filter(|(p, _)| **p != lock))
    };
    assert!(same(&common::file_bytes(&cwd.join("p")), &study), "the study's folder was left as it was");
}

fn assert_clean_one_line(o: &Output) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
    assert!(err.starts_with("error: "), "{err}");
}

/// `una pipeline` into `p` under `cwd` at the reduced scale, training for
/// `steps`, its stderr piped.
fn spawn_pipeline(cwd: &Path, steps: &str) -> std::process::Child {
    let args = ["pipeline", "--out", "p", "--steps", steps, "--learning-starts", "200", "--demos-per-driver", "1", "--eval-episodes", "1"];
    Command::new(env!("CARGO_BIN_EXE_una"))
        .args(args)
        .current_dir(cwd)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap()
}

#[test]
fn ctrl_c_in_the_training_stage_stops_with_a_checkpoint_and_says_how_to_go_on() {
    let dir = tempfile::tempdir().unwrap();
    let child = spawn_pipeline(dir.path(), "1000000");
    // una-sac trains first; once an episode with updates is logged, Ctrl-C.
    let metrics = dir.path().join("p/runs/una-sac/metrics.csv");
    let t0 = std::time::Instant::now();
    while std::fs::read_to_string(&metrics).map_or(0, |t| t.lines().filter(|l| l.split(',').nth(6).is_some_and(|v| !v.is_empty())).count())
        < 2
    {
        assert!(t0.elapsed().as_secs() < 300, "no episode with updates logged");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    // Meanwhile the folder is this pipeline's, and the run its stage's: a
    // second pipeline, or another run in the run's folder, is refused and
    // writes nothing.
    let rows = read(&metrics).lines().count();
    for (args, want) in [
        (
            &["pipeline", "--out", "p", "--steps", "1000000", "--learning-starts", "200", "--demos-per-driver", "1"][..],
            "another `una pipeline` is running in this folder",
        ),
        (&["train", "--env", "pendulum", "--steps", "10", "--out", "p/runs/una-sac"][..], "another process is training this run"),
    ] {
        let o = una(args, dir.path());
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        assert!(
            !o.status.success() && err.trim_end().lines().last().is_some_and(|l| l.starts_with("error:") && l.contains(want)),
            "{args:?}: {err}"
        );
    }
    assert!(read(&metrics).lines().count() >= rows, "the run's metrics were not cut");
    assert!(Command::new("kill").args(["-s", "INT", &child.id().to_string()]).status().unwrap().success());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    let last = err.trim_end().lines().last().unwrap_or_default();
    assert!(!o.status.success() && last.starts_with("error: interrupted at step "), "{err}");
    assert!(last.ends_with("run the same una pipeline command again to go on from there"), "{last}");
    let meta = json(&dir.path().join("p/runs/una-sac/checkpoint/meta.json"));
    assert!(meta["step"].as_u64().is_some_and(|s| s > 200 && last.contains(&format!("step {s}:"))), "{meta} {last}");
}

#[test]
fn a_signal_in_a_stage_that_does_not_catch_it_ends_the_pipeline() {
    use std::io::BufRead as _;
    use std::os::unix::process::ExitStatusExt as _;
    // The recording stage catches SIGINT and SIGTERM (to stop with the
    // episodes saved); the fitting stage after it keeps their default
    // action: the signal ends the pipeline there, rather than being lost.
    let dir = tempfile::tempdir().unwrap();
    let mut child = spawn_pipeline(dir.path(), "400");
    // Read on another thread to the end, so that the pipeline's writes to
    // stderr never fail.
    let stderr = std::io::BufReader::new(child.stderr.take().unwrap());
    let (tx, rx) = std::sync::mpsc::channel();
    let reader = std::thread::spawn(move || {
        for line in stderr.lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let mut seen = Vec::new();
    while let Ok(line) = rx.recv_timeout(std::time::Duration::from_secs(120)) {
        let fitting = line.starts_with("$ una fit-human");
        seen.push(line);
        if fitting {
            break;
        }
    }
    assert!(seen.last().is_some_and(|l| l.starts_with("$ una fit-human")), "no fitting stage: {seen:?}");
    assert!(Command::new("kill").args(["-s", "TERM", &child.id().to_string()]).status().unwrap().success());
    let t0 = std::time::Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if t0.elapsed().as_secs() > 120 {
            let _ = child.kill();
            panic!("SIGTERM in the fitting stage did not end the pipeline");
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    };
    reader.join().unwrap();
    seen.extend(rx.try_iter());
    assert_eq!(status.signal(), Some(15), "ended by SIGTERM's default action: {status:?} {seen:?}");
    assert!(!dir.path().join("p/runs").exists(), "no stage after the fitting ran");
}
