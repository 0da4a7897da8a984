//! `una experiment`: the `--quick` grid produces every figure and the report;
//! an experiment killed mid-way and re-run ends with the same results as one
//! that ran through; a changed experiment file redoes what it touches; one on a given dataset
//! (`demos`, `--demos`) fits and trains on it and only reads it; `--emit slurm` writes a valid job array; `--collect` on
//! copied run folders reproduces the report; bad input is a clean error.

#![allow(clippy::expect_used, clippy::unwrap_used)] // test code: a failed expect is a failed test

mod common;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

fn assets() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets")
}

fn una_cmd(args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_una"));
    c.arg("--assets").arg(assets()).args(args);
    c
}

fn una(args: &[&str]) -> Output {
    una_cmd(args).output().unwrap()
}

fn ok(o: &Output) {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn quick_experiment_writes_every_figure_and_the_report_and_collect_reproduces_it() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("quick");
    let o = una(&["experiment", "--quick", "--jobs", "2", "--out", out.to_str().unwrap()]);
    ok(&o);
    let figs = out.join("figures");
    for (name, series) in [
        ("fig4-training", 5),
        ("fig5-estimators", 2),
        ("fig6-uncertainty", 2),
        ("fig7-success", 0),
        ("fig8-return", 5),
        ("fig9-survival-smoothness", 3),
    ] {
        let svg = std::fs::read_to_string(figs.join(format!("{name}.svg"))).unwrap();
        assert!(svg.starts_with("<svg") && svg.len() > 2_000, "{name}.svg");
        common::check_figure(&figs.join(format!("{name}.png")), series);
    }
    // The heatmap: green cells for successes, pale ones for failures.
    let (_, _, px) = common::png_pixels(&figs.join("fig7-success.png"));
    let green = |p: &[u8; 3]| i32::from(p[1]) > i32::from(p[0]) + 40 && i32::from(p[1]) > i32::from(p[2]) + 40;
    assert!(px.iter().any(green), "no green cell");
    // The bird's-eye trajectory overlays, drawn by the renderer: sac's blue trail is there.
    #[cfg(feature = "render")]
    for task in ["t1-straight", "t2-curve"] {
        let img = una::render::Image::load_png(&figs.join(format!("trajectories-{task}.png"))).unwrap();
        let blue = img.rgba.chunks_exact(4).filter(|p| p[2] > 140 && i32::from(p[2]) > i32::from(p[0]) + 80).count();
        assert!(blue > 30, "{task}: {blue} trail pixels of sac");
    }
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    for id in 'a'..='h' {
        assert!(report.contains(&format!("| ({id}) ")), "claim ({id}) missing");
    }
    assert!(
        report.matches("**reproduced**").count() + report.matches("**partly**").count() + report.matches("**not reproduced**").count() >= 6
    );
    for section in [
        "## Success rate (Fig. 7)",
        "## Evaluation return (Fig. 8)",
        "## Survival steps and smoothness (Fig. 9)",
        "## Final training return",
    ] {
        assert!(report.contains(section), "{section}");
    }
    for method in ["una-sac", "una-k1", "sac", "ula-sac", "hil-sac", "rpl-sac"] {
        assert!(report.contains(&format!("\n| {method} |")), "{method} row");
    }
    // How far training leaned on the corrector: a share for the methods
    // with a human, none for sac, and its relation to evaluation success.
    assert!(report.contains("| noise-free success | final takeover share |"));
    let final_row =
        |method: &str| report.lines().find(|l| l.starts_with(&format!("| t1-straight | {method} | moment |"))).unwrap().to_owned();
    assert!(final_row("sac").ends_with("| – |"), "{}", final_row("sac"));
    assert!(final_row("una-sac").ends_with("% |"), "{}", final_row("una-sac"));
    // Each group's mean noise-free evaluation success beside its training
    // numbers, the estimator study's included.
    for row in [final_row("sac"), final_row("una-sac")] {
        let cells: Vec<&str> = row.split('|').map(str::trim).collect();
        assert!(cells[7].ends_with('%'), "noise-free success: {row}");
    }
    assert!(report.lines().any(|l| l.starts_with("| t2-curve | ula-sac | ensemble |") && l.matches('%').count() == 2), "{report}");
    assert!(report.contains("## Corrections in training, none in evaluation"));
    assert!(report.contains("- t1-straight: over the 10 runs with a corrector"), "five methods with a human × two seeds");
    // Every run on its own line of the per-seed table: success, and its AI
    // alone's and the takeover share where there is a human.
    assert!(report.contains("| task | method | estimator | seed 1 | seed 2 |"));
    let seed_rows: Vec<&str> =
        report.split("## Per seed").nth(1).unwrap().lines().filter(|l| l.starts_with("| t1-") || l.starts_with("| t2-")).collect();
    assert_eq!(seed_rows.len(), 6 * 2 + 3 * 2 * 2, "one line per task, method and estimator: {seed_rows:?}");
    let sac_seeds = seed_rows.iter().find(|l| l.starts_with("| t2-curve | sac | moment |")).unwrap();
    assert_eq!(sac_seeds.matches('%').count(), 2, "success only: {sac_seeds}");
    let una_seeds = seed_rows.iter().find(|l| l.starts_with("| t2-curve | una-sac | double-q |")).unwrap();
    assert_eq!(una_seeds.matches('%').count(), 6, "success, its AI alone's and the takeover share: {una_seeds}");
    // 48 runs, each with its config, metrics, checkpoint and evaluation.
    let runs: Vec<PathBuf> = glob_done(&out.join("runs"));
    assert_eq!(runs.len(), 6 * 2 * 2 + 3 * 2 * 2 * 2);
    for r in &runs {
        for f in ["config.json", "metrics.csv", "checkpoint/meta.json", "eval/eval.json", "eval/episodes.csv", "eval/steps.csv"] {
            assert!(r.join(f).is_file(), "{}/{f}", r.display());
        }
    }
    // A second invocation has nothing to do.
    let o = una(&["experiment", "--quick", "--out", out.to_str().unwrap()]);
    ok(&o);
    assert!(String::from_utf8_lossy(&o.stderr).contains("48 runs: 48 finished, 0 to run"));

    // --collect on a copy of the run folders, elsewhere, gives the same report.
    let copy = dir.path().join("copied");
    let status = Command::new("cp").arg("-r").arg(out.join("runs")).arg(&copy).status().unwrap();
    assert!(status.success());
    let again = dir.path().join("collected");
    ok(&una(&["experiment", "--quick", "--collect", copy.to_str().unwrap(), "--out", again.to_str().unwrap()]));
    assert_eq!(std::fs::read_to_string(again.join("report.md")).unwrap(), report);
    assert!(again.join("figures/fig6-uncertainty.png").is_file());
    // A report into a folder of something else is refused, the folder unchanged.
    let notes = dir.path().join("notes");
    std::fs::create_dir_all(&notes).unwrap();
    std::fs::write(notes.join("report.txt"), "mine").unwrap();
    let o = una(&["experiment", "--quick", "--collect", copy.to_str().unwrap(), "--out", notes.to_str().unwrap()]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("which is not an experiment's report"), "{o:?}");
    assert_eq!(std::fs::read_dir(&notes).unwrap().count(), 1);
}

fn glob_done(root: &Path) -> Vec<PathBuf> {
    let mut runs: Vec<PathBuf> = common::files_under(root)
        .into_iter()
        .filter(|p| p.ends_with("done.json"))
        .filter_map(|p| p.parent().map(Path::to_path_buf))
        .collect();
    runs.sort();
    runs
}

const TINY: &str = r#"
name = "tiny"
methods = ["sac", "una-sac"]
scenarios = ["t1-straight"]
seeds = [1]
steps = 900
learning_starts = 200
checkpoint_every = 200
corrector = "steady"
demos_per_driver = 1
eval_episodes = 2
eval_seed = 1000
noise = ["none", "han"]
noise_std = 0.05
hidden = 32
batch_size = 32

[quick]
seeds = [1]
steps = 300
learning_starts = 100
eval_episodes = 1
demos_per_driver = 1
"#;

/// What must match between two experiments: training metrics without the
/// wall-clock column, and every evaluation output.
fn results(root: &Path) -> Vec<(String, String)> {
    let mut out = Vec::new();
    for run in glob_done(&root.join("runs")) {
        let rel = run.strip_prefix(root).unwrap().display().to_string();
        let metrics = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
        let no_clock: Vec<String> = metrics.lines().map(|l| l.rsplit_once(',').map_or(l, |(a, _)| a).to_owned()).collect();
        out.push((format!("{rel}/metrics.csv"), no_clock.join("\n")));
        for f in ["eval/eval.json", "eval/episodes.csv", "eval/steps.csv"] {
            let text = std::fs::read_to_string(run.join(f)).unwrap();
            // eval.json names the run folder, which differs between the two experiments.
            let text = text.replace(root.to_str().unwrap(), "ROOT");
            out.push((format!("{rel}/{f}"), text));
        }
    }
    out
}

#[test]
fn an_experiment_killed_mid_way_and_rerun_matches_one_that_ran_through() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("tiny.toml");
    std::fs::write(&cfg, TINY).unwrap();
    // The uninterrupted experiment is stopped (SIGSTOP of its process group,
    // as `kill -STOP` or Ctrl-Z would) for 4 s once its first run is done:
    // the same results, and the stop counted nowhere.
    let whole = dir.path().join("whole");
    let mut cmd = una_cmd(&["experiment", "--config", cfg.to_str().unwrap(), "--out", whole.to_str().unwrap()]);
    std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
    let child = cmd.stdout(std::process::Stdio::null()).stderr(std::process::Stdio::piped()).spawn().unwrap();
    // Stopped once the timeline has the first run's end: its marker is
    // written a moment before (by the worker, which then starts the second
    // run), and a stop in between would fall outside the span measured below.
    let start = Instant::now();
    let noted = |dir: &Path, id: &str| {
        std::fs::read_to_string(dir.join("timeline.jsonl")).is_ok_and(|t| t.lines().any(|l| l.contains(&format!("\"id\":\"{id}\""))))
    };
    while !noted(&whole, "t1-straight/sac-moment/s1") {
        assert!(start.elapsed() < Duration::from_secs(300), "timed out waiting for the first run");
        std::thread::sleep(Duration::from_millis(20));
    }
    let group = format!("-{}", child.id());
    assert!(Command::new("kill").args(["-s", "STOP", "--", &group]).status().unwrap().success());
    std::thread::sleep(Duration::from_secs(4));
    assert!(Command::new("kill").args(["-s", "CONT", "--", &group]).status().unwrap().success());
    let o = child.wait_with_output().unwrap();
    ok(&o);
    let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(stderr.contains("not counting 0m0"), "the stop is reported: {stderr}");

    // The same experiment, killed (with its children, as Ctrl-C would) while
    // the second run trains, after the first run has finished.
    let cut = dir.path().join("cut");
    let mut cmd = una_cmd(&["experiment", "--config", cfg.to_str().unwrap(), "--out", cut.to_str().unwrap()]);
    std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
    let mut child = cmd.stdout(std::process::Stdio::null()).stderr(std::process::Stdio::null()).spawn().unwrap();
    let second = cut.join("runs/t1-straight/una-sac-moment/s1");
    let first_done = cut.join("runs/t1-straight/sac-moment/s1/done.json");
    let start = Instant::now();
    loop {
        let step = std::fs::read_to_string(second.join("checkpoint/meta.json"))
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .and_then(|v| v["step"].as_u64());
        if first_done.is_file() && step.is_some_and(|s| (200..900).contains(&s)) {
            break;
        }
        assert!(child.try_wait().unwrap().is_none(), "the experiment finished before it could be interrupted");
        assert!(start.elapsed() < Duration::from_secs(300), "timed out waiting for the second run");
        std::thread::sleep(Duration::from_millis(20));
    }
    let pgid = child.id();
    assert!(pgid > 1);
    let group = format!("-{pgid}");
    assert!(Command::new("kill").args(["-s", "KILL", "--", &group]).status().unwrap().success());
    let _ = child.wait();
    assert!(!second.join("done.json").exists());
    let o = una(&["experiment", "--config", cfg.to_str().unwrap(), "--out", cut.to_str().unwrap()]);
    ok(&o);
    assert!(String::from_utf8_lossy(&o.stderr).contains("2 runs: 1 finished, 1 to run"), "{}", String::from_utf8_lossy(&o.stderr));

    let (a, b) = (results(&whole), results(&cut));
    assert_eq!(a.len(), 8);
    let names: BTreeSet<_> = a.iter().map(|x| x.0.clone()).collect();
    assert_eq!(names, b.iter().map(|x| x.0.clone()).collect());
    for ((name, x), (_, y)) in a.iter().zip(&b) {
        assert!(x == y, "{name} differs after the interruption");
    }
    assert_eq!(std::fs::read_to_string(whole.join("report.md")).unwrap(), std::fs::read_to_string(cut.join("report.md")).unwrap());
    // The timelines: one invocation that ran both runs; two, the second
    // starting with the first run finished and running the other.
    let events = |dir: &Path| -> Vec<serde_json::Value> {
        std::fs::read_to_string(dir.join("timeline.jsonl")).unwrap().lines().filter_map(|l| serde_json::from_str(l).ok()).collect()
    };
    let kinds = |e: &[serde_json::Value]| e.iter().map(|v| v["event"].as_str().unwrap().to_owned()).collect::<Vec<_>>();
    let w = events(&whole);
    let stops: Vec<f64> = w.iter().filter(|v| v["event"] == "stopped").filter_map(|v| v["seconds"].as_f64()).collect();
    assert!(stops.len() == 1 && (3.0..30.0).contains(&stops[0]), "one stop of about 4 s: {w:?}");
    let unwatched: Vec<serde_json::Value> = w.iter().filter(|v| v["event"] != "stopped" && v["event"] != "alive").cloned().collect();
    assert_eq!(kinds(&unwatched), ["start", "run", "run", "end"]);
    // Its running time is its span less the stop, within the watch's tick.
    let (first, last) = (&w[0], &w[w.len() - 1]);
    let span = last["unix_s"].as_f64().unwrap() - first["unix_s"].as_f64().unwrap();
    let running = last["running_s"].as_f64().unwrap();
    assert!((span - stops[0] - running).abs() < 1.0, "span {span} s, stopped {} s, running {running} s", stops[0]);
    // Nor does the run that was stopped: it ran from the first run's end
    // (one job) to its own.
    let second: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(whole.join("runs/t1-straight/una-sac-moment/s1/done.json")).unwrap()).unwrap();
    let at = |id: &str| w.iter().find(|v| v["id"] == id).unwrap();
    let (one, two) = (at("t1-straight/sac-moment/s1"), at("t1-straight/una-sac-moment/s1"));
    let its_span = two["unix_s"].as_f64().unwrap() - one["unix_s"].as_f64().unwrap();
    let seconds = second["seconds"].as_f64().unwrap();
    assert!(seconds < its_span - stops[0] + 1.0 && seconds > its_span - stops[0] - 1.0, "{seconds} s of {its_span} s");
    assert_eq!(two["seconds"], second["seconds"]);
    let e = events(&cut);
    let starts: Vec<&serde_json::Value> = e.iter().filter(|v| v["event"] == "start").collect();
    assert_eq!(starts.len(), 2, "{e:?}");
    assert_eq!(starts[1]["finished"], 1);
    assert_eq!(kinds(&e).last().map(String::as_str), Some("end"));
    assert!(String::from_utf8_lossy(&o.stderr).contains("over 2 invocation(s)"), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn a_larger_budget_continues_finished_runs_from_their_checkpoints() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("tiny.toml");
    let out = dir.path().join("out");
    let run_in = |steps: u64, out: &Path| {
        std::fs::write(&cfg, TINY.replace("steps = 900", &format!("steps = {steps}"))).unwrap();
        let o = una(&["experiment", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        ok(&o);
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    let run = |steps: u64| run_in(steps, &out);
    // Run in one folder, continued in another (a copied or moved
    // experiment: its runs' checkpoints name the old folder's human model
    // and demonstrations).
    let first = dir.path().join("first");
    run_in(400, &first);
    std::fs::rename(&first, &out).unwrap();
    // A file of ours in each finished run: a run started over loses it
    // with its folder, one continued keeps it.
    let runs = ["runs/t1-straight/sac-moment/s1", "runs/t1-straight/una-sac-moment/s1"];
    let seconds = |r: &str| {
        let marker: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join(r).join("done.json")).unwrap()).unwrap();
        marker["seconds"].as_f64().unwrap()
    };
    let first_seconds: Vec<f64> = runs.iter().map(|r| seconds(r)).collect();
    for r in runs {
        std::fs::write(out.join(r).join("kept.txt"), "").unwrap();
    }
    let stderr = run(800);
    assert!(stderr.contains("2 runs: 0 finished, 2 to run"), "{stderr}");
    for r in runs {
        let d = out.join(r);
        assert!(d.join("kept.txt").is_file(), "{r} was started over, not continued");
        let marker: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(d.join("done.json")).unwrap()).unwrap();
        assert_eq!(marker["steps"], 800);
        let meta: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(d.join("checkpoint/meta.json")).unwrap()).unwrap();
        assert_eq!(meta["step"], 800);
        // One training history: the final evaluations of both budgets (a
        // run started over would have the second only), and the test
        // episodes redone.
        let metrics = std::fs::read_to_string(d.join("metrics.jsonl")).unwrap();
        let evals: Vec<u64> = metrics
            .lines()
            .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
            .filter(|v| v["kind"] == "eval")
            .filter_map(|v| v["record"]["step"].as_u64())
            .collect();
        assert_eq!(evals, [400, 800], "{r}");
        assert!(d.join("eval/eval.json").is_file());
    }
    for (r, first) in runs.iter().zip(first_seconds) {
        // The marker's seconds are the whole run's, both budgets.
        assert!(seconds(r) > first, "{r}: {} s after {first} s", seconds(r));
    }
    // A smaller budget than a run's starts it over.
    let stderr = run(300);
    assert!(stderr.contains("2 runs: 0 finished, 2 to run"), "{stderr}");
    assert!(!out.join(runs[0]).join("kept.txt").exists());
    assert!(out.join("replaced").join(runs[0]).join("1/kept.txt").is_file(), "kept aside");
}

#[test]
fn a_changed_experiment_file_redoes_what_the_change_touches_and_keeps_the_rest() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("tiny.toml");
    let out = dir.path().join("out");
    let (sac, una_sac) = (out.join("runs/t1-straight/sac-moment/s1"), out.join("runs/t1-straight/una-sac-moment/s1"));
    let run = |toml: &str| {
        std::fs::write(&cfg, toml).unwrap();
        let o = una(&["experiment", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        ok(&o);
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    // A file of ours in a run: a run started over loses it with its folder.
    let mark = |run: &Path| std::fs::write(run.join("kept.txt"), "").unwrap();
    let kept = |run: &Path| run.join("kept.txt").is_file();
    let read = |p: PathBuf| std::fs::read_to_string(p).unwrap();
    let base = TINY.replace("steps = 900", "steps = 300");
    run(&base);
    mark(&sac);
    mark(&una_sac);
    let (sac_metrics, sac_eval) = (read(sac.join("metrics.csv")), read(sac.join("eval/eval.json")));
    // A finished run of an older version has no training.json: taken to
    // match, and given one, so that a change from now on is noticed.
    std::fs::remove_file(sac.join("training.json")).unwrap();
    let stderr = run(&base);
    assert!(stderr.contains("2 runs: 2 finished, 0 to run"), "{stderr}");
    assert!(sac.join("training.json").is_file());

    // Other evaluation settings redo sac's evaluation only; another
    // corrector starts una-sac over (sac has no human to be corrected).
    let changed = base.replace("noise_std = 0.05", "noise_std = 0.2").replace("corrector = \"steady\"", "corrector = \"none\"");
    let stderr = run(&changed);
    assert!(stderr.contains("2 runs: 0 finished, 2 to run"), "{stderr}");
    assert!(kept(&sac) && !kept(&una_sac), "sac kept, una-sac started over");
    // What was started over is kept aside, not deleted.
    let aside = |run: &str, n: u32| out.join("replaced/runs/t1-straight").join(run).join("s1").join(n.to_string());
    assert!(aside("una-sac-moment", 1).join("kept.txt").is_file() && aside("una-sac-moment", 1).join("done.json").is_file());
    assert_eq!(read(sac.join("metrics.csv")), sac_metrics, "sac was not trained again");
    assert_ne!(read(sac.join("eval/eval.json")), sac_eval, "sac was evaluated again");
    let marker: serde_json::Value = serde_json::from_str(&read(sac.join("done.json"))).unwrap();
    assert_eq!(marker["evaluation"]["noise_std"], 0.2);
    let training: serde_json::Value = serde_json::from_str(&read(una_sac.join("training.json"))).unwrap();
    assert_eq!(training["corrector"], "none");

    // Other demonstrations: recorded again, a new human model, una-sac over.
    mark(&una_sac);
    let stderr = run(&changed.replace("demos_per_driver = 1\neval_episodes = 2", "demos_per_driver = 2\neval_episodes = 2"));
    assert!(stderr.contains("recording 2 demonstrations per scripted driver"), "{stderr}");
    assert!(stderr.contains("2 runs: 1 finished, 1 to run"), "{stderr}");
    assert!(kept(&sac) && !kept(&una_sac));
    assert!(aside("una-sac-moment", 2).join("kept.txt").is_file());
    let old_demos = out.join("replaced/prep/t1-straight/demos/1");
    assert!(old_demos.is_dir() && out.join("replaced/prep/t1-straight/human/1/meta.json").is_file());

    // Other networks: both over.
    mark(&una_sac);
    let stderr = run(&changed
        .replace("hidden = 32", "hidden = 16")
        .replace("demos_per_driver = 1\neval_episodes = 2", "demos_per_driver = 2\neval_episodes = 2"));
    assert!(stderr.contains("2 runs: 0 finished, 2 to run"), "{stderr}");
    assert!(!kept(&sac) && !kept(&una_sac));
    assert!(aside("sac-moment", 1).join("kept.txt").is_file() && aside("una-sac-moment", 3).join("kept.txt").is_file());

    // Trust on: una-sac over with it, sac kept (its arbitration has no σ_h).
    mark(&sac);
    mark(&una_sac);
    let networks = changed
        .replace("hidden = 32", "hidden = 16")
        .replace("demos_per_driver = 1\neval_episodes = 2", "demos_per_driver = 2\neval_episodes = 2");
    let stderr = run(&networks.replace("\n[quick]", "trust = 2.0\nprobe_share = 0.1\n\n[quick]"));
    assert!(stderr.contains("2 runs: 1 finished, 1 to run"), "{stderr}");
    assert!(kept(&sac) && !kept(&una_sac));
    let config: serde_json::Value = serde_json::from_str(&read(una_sac.join("config.json"))).unwrap();
    assert_eq!((config["shared"]["trust"].as_f64(), config["shared"]["probe_share"].as_f64()), (Some(2.0), Some(0.1)));
    let training: serde_json::Value = serde_json::from_str(&read(una_sac.join("training.json"))).unwrap();
    assert_eq!(training["trust"], 2.0);
    assert!(serde_json::from_str::<serde_json::Value>(&read(sac.join("config.json"))).unwrap()["shared"].get("trust").is_none());

    // A method taken out of the file: its finished run stays on disk and out
    // of the grid's report.
    let report = || read(out.join("report.md"));
    assert!(report().contains("2 main-grid runs"), "{}", report());
    let stderr = run(&changed
        .replace("hidden = 32", "hidden = 16")
        .replace("demos_per_driver = 1\neval_episodes = 2", "demos_per_driver = 2\neval_episodes = 2")
        .replace("methods = [\"sac\", \"una-sac\"]", "methods = [\"sac\"]"));
    assert!(stderr.contains("1 runs: 1 finished, 0 to run") && stderr.contains("1 finished run(s)"), "{stderr}");
    assert!(report().contains("1 main-grid runs") && una_sac.join("done.json").is_file(), "{}", report());
}

/// The processes `pid` has started (every thread's children).
fn children(pid: u32) -> Vec<u32> {
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) else { return Vec::new() };
    tasks
        .filter_map(|t| std::fs::read_to_string(t.ok()?.path().join("children")).ok())
        .flat_map(|c| c.split_whitespace().filter_map(|p| p.parse().ok()).collect::<Vec<u32>>())
        .collect()
}

/// Whether `pid` still runs (a zombie no longer does).
fn running(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .ok()
        .and_then(|s| s.rsplit_once(')').map(|(_, rest)| !rest.trim_start().starts_with('Z')))
        .unwrap_or(false)
}

#[cfg(target_os = "linux")]
#[test]
fn the_runs_of_an_experiment_that_is_killed_alone_stop_with_it() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("tiny.toml");
    std::fs::write(&cfg, TINY).unwrap();
    let out = dir.path().join("out");
    // Killed on its own (not its process group, unlike Ctrl-C) while a run trains.
    let mut child = una_cmd(&["experiment", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let first = out.join("runs/t1-straight/sac-moment/s1");
    let start = Instant::now();
    let runs = loop {
        let kids = children(child.id());
        if first.join("config.json").is_file() && !kids.is_empty() {
            break kids;
        }
        assert!(child.try_wait().unwrap().is_none(), "the experiment finished before it could be killed");
        assert!(start.elapsed() < Duration::from_secs(300), "timed out waiting for the first run");
        std::thread::sleep(Duration::from_millis(20));
    };
    child.kill().unwrap();
    let _ = child.wait();
    let start = Instant::now();
    while runs.iter().any(|p| running(*p)) {
        assert!(start.elapsed() < Duration::from_secs(20), "the experiment's runs {runs:?} kept running after it was killed");
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(!first.join("done.json").exists());
}

/// The step of the checkpoint in run folder `run`, if it has one.
fn checkpoint_step(run: &Path) -> Option<u64> {
    let text = std::fs::read_to_string(run.join("checkpoint/meta.json")).ok()?;
    serde_json::from_str::<serde_json::Value>(&text).ok()?["step"].as_u64()
}

/// Episodes logged in run folder `run`.
fn episodes(run: &Path) -> usize {
    std::fs::read_to_string(run.join("metrics.csv")).map_or(0, |t| t.lines().count().saturating_sub(1))
}

#[cfg(target_os = "linux")]
#[test]
fn ctrl_c_or_sigterm_stops_the_grid_with_a_checkpoint_and_a_rerun_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("tiny.toml");
    // No periodic checkpoint: any checkpoint is the interrupt's.
    std::fs::write(&cfg, TINY.replace("steps = 900", "steps = 3000").replace("checkpoint_every = 200", "checkpoint_every = 100000"))
        .unwrap();
    let out = dir.path().join("out");
    let second = out.join("runs/t1-straight/una-sac-moment/s1");
    let mut at = 0;
    // Ctrl-C in a terminal (SIGINT to the experiment and its runs at once),
    // then SIGTERM to the experiment alone (which passes it on), each once
    // the second run has logged another episode.
    for (signal, group) in [("INT", true), ("TERM", false)] {
        let mut cmd = una_cmd(&["experiment", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
        let mut child = cmd.stdout(std::process::Stdio::null()).stderr(std::process::Stdio::piped()).spawn().unwrap();
        let logged = episodes(&second);
        let start = Instant::now();
        while episodes(&second) <= logged {
            assert!(child.try_wait().unwrap().is_none(), "the experiment finished before it could be interrupted");
            assert!(start.elapsed() < Duration::from_secs(300), "timed out waiting for the second run");
            std::thread::sleep(Duration::from_millis(20));
        }
        if group {
            // A second grid on the same folder meanwhile is refused.
            assert_clean_error(
                &una(&["experiment", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()]),
                "another `una experiment` is running in this folder",
            );
        }
        let target = if group { format!("-{}", child.id()) } else { child.id().to_string() };
        assert!(Command::new("kill").args(["-s", signal, "--", &target]).status().unwrap().success());
        let o = child.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
        assert!(!o.status.success(), "SIG{signal}: {stderr}");
        assert_eq!(o.status.code(), Some(1), "SIG{signal}: a clean error, not a kill: {stderr}");
        let last = stderr.lines().last().unwrap_or("");
        assert!(
            last.starts_with("error: interrupted: 1 of 2 runs finished, 1 stopped (t1-straight/una-sac-moment/s1)")
                && last.contains("run the same una experiment command again"),
            "SIG{signal}: {stderr}"
        );
        assert!(stderr.contains("t1-straight/una-sac-moment/s1 interrupted: interrupted at step "), "SIG{signal}: {stderr}");
        assert!(!stderr.contains("--resume"), "the run's own advice is not the experiment's: {stderr}");
        if group {
            // (Whether the second run is running yet or still left is a race.)
            assert!(stderr.contains("[1/2 done, "), "the first run's progress line: {stderr}");
        } else {
            assert!(stderr.contains("2 runs: 1 finished, 1 to run"), "{stderr}");
        }
        // The run wrote a checkpoint at its step, past the last one.
        let step = checkpoint_step(&second).unwrap_or_else(|| panic!("SIG{signal}: no checkpoint: {stderr}"));
        assert!(step > at && step < 3000, "SIG{signal}: checkpoint at {step}, the one before at {at}");
        assert!(stderr.contains(&format!("interrupted at step {step}: a checkpoint is written in")), "{stderr}");
        at = step;
        assert!(!second.join("done.json").exists());
        let timeline = std::fs::read_to_string(out.join("timeline.jsonl")).unwrap();
        let events: Vec<serde_json::Value> = timeline.lines().filter_map(|l| serde_json::from_str(l).ok()).collect();
        let end = events.iter().rev().find(|v| v["event"] != "alive").unwrap();
        assert!(end["event"] == "end" && end["interrupted"] == true, "{timeline}");
        assert!(events.iter().any(|v| v["event"] == "interrupted" && v["id"] == "t1-straight/una-sac-moment/s1"), "{timeline}");
    }
    // Run again, it goes on from the last checkpoint to the end.
    let o = una(&["experiment", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    ok(&o);
    assert!(second.join("done.json").is_file());
    assert_eq!(checkpoint_step(&second), Some(3000));
    let log = std::fs::read_to_string(second.with_extension("log")).unwrap();
    assert_eq!(log.matches("interrupted at step").count(), 2, "{log}");
}

#[test]
fn a_run_whose_experiment_has_ended_does_not_start() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("paper");
    let mut c = una_cmd(&["experiment", "--emit", "slurm", "--out", out.to_str().unwrap()]);
    // Not this process's parent: the test is.
    let o = c.env("UNA_EXPERIMENT_PID", "1").output().unwrap();
    #[cfg(target_os = "linux")]
    {
        assert_clean_error(&o, "the experiment that started this process (process 1");
        assert!(!out.exists(), "it ran");
    }
    let o = una_cmd(&["experiment", "--emit", "slurm", "--out", out.to_str().unwrap()])
        .env("UNA_EXPERIMENT_PID", std::process::id().to_string())
        .output()
        .unwrap();
    ok(&o);
    assert_clean_error(
        &una_cmd(&["experiment", "--emit", "slurm"]).env("UNA_EXPERIMENT_PID", "x").output().unwrap(),
        "is not a process id",
    );
}

#[test]
fn emit_slurm_writes_a_valid_array_of_every_run() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("paper");
    ok(&una(&["experiment", "--emit", "slurm", "--out", out.to_str().unwrap()]));
    let script = out.join("slurm/array.sbatch");
    let status = Command::new("bash").arg("-n").arg(&script).status().unwrap();
    assert!(status.success(), "bash -n failed");
    let text = std::fs::read_to_string(&script).unwrap();
    let runs = 6 * 2 * 5 + 3 * 2 * 2 * 5;
    assert!(text.contains(&format!("#SBATCH --array=0-{}\n", runs - 1)), "{text}");
    assert!(text.contains("--run-index \"$SLURM_ARRAY_TASK_ID\"") && text.contains("--prepare-only"));
    let commands = std::fs::read_to_string(out.join("slurm/commands.txt")).unwrap();
    assert_eq!(commands.lines().count(), runs);
    assert!(commands.lines().next().unwrap().starts_with("0\tt1-straight/una-sac-moment/s1\t"));
    // Nothing ran.
    assert!(!out.join("runs").exists() && !out.join("prep").exists());
}

/// The job array's script run as Slurm runs it, two tasks side by side: the
/// shared preparation under its lock, each task its run, the record both
/// read left as it was; `--collect` then counts every run, and names one
/// taken away.
#[test]
fn a_job_array_s_tasks_run_side_by_side_and_collect_names_a_run_missing() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("tiny.toml");
    std::fs::write(&cfg, TINY).unwrap();
    let out = dir.path().join("array");
    let (cfg_s, out_s) = (cfg.to_str().unwrap(), out.to_str().unwrap());
    ok(&una(&["experiment", "--config", cfg_s, "--emit", "slurm", "--out", out_s]));
    let record = out.join("experiment.json");
    let stamp = |p: &Path| {
        use std::os::unix::fs::MetadataExt as _;
        let m = std::fs::metadata(p).unwrap();
        (m.ino(), m.mtime_nsec(), std::fs::read_to_string(p).unwrap())
    };
    let before = stamp(&record);
    let tasks: Vec<std::process::Child> = (0..2)
        .map(|k| {
            Command::new("bash")
                .arg(out.join("slurm/array.sbatch"))
                .env("SLURM_ARRAY_TASK_ID", k.to_string())
                .env("UNA", env!("CARGO_BIN_EXE_una"))
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for t in tasks {
        ok(&t.wait_with_output().unwrap());
    }
    assert_eq!(stamp(&record), before, "no task replaced the record the others read");
    assert_eq!(glob_done(&out.join("runs")).len(), 2);
    let o = una(&["experiment", "--config", cfg_s, "--collect", out_s]);
    ok(&o);
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("2 main-grid runs"), "both runs counted: {report}");
    assert!(!report.contains("Incomplete"), "{report}");
    // Without --config, the folder's own experiment file; a run set aside
    // in replaced/ is no run of it, and a second copy of a run is refused.
    let sac = glob_done(&out.join("runs")).into_iter().find(|r| r.to_string_lossy().contains("/sac-")).unwrap();
    common::copy_dir(&sac, &out.join("replaced/runs/t1-straight/sac-moment/s1/1"));
    let o = una(&["experiment", "--collect", out_s]);
    ok(&o);
    assert!(String::from_utf8_lossy(&o.stderr).contains("tiny.toml (from experiment.json)"), "{o:?}");
    assert!(std::fs::read_to_string(out.join("report.md")).unwrap().contains("2 main-grid runs"));
    common::copy_dir(&sac, &out.join("runs-copy/sac"));
    assert_clean_error(&una(&["experiment", "--collect", out_s]), "is in two folders");
    std::fs::remove_dir_all(out.join("runs-copy")).unwrap();
    // A metrics row with a field too many is refused, naming its line.
    let metrics = sac.join("metrics.csv");
    let good = std::fs::read_to_string(&metrics).unwrap();
    std::fs::write(&metrics, format!("{}1,\n", good)).unwrap();
    assert_clean_error(&una(&["experiment", "--collect", out_s]), "metrics.csv:");
    std::fs::write(&metrics, good).unwrap();
    // A run taken away: --collect names it, in the report's first lines and
    // its error, and fails unless told to accept it.
    let gone = glob_done(&out.join("runs")).into_iter().find(|r| r.to_string_lossy().contains("una-sac")).unwrap();
    std::fs::remove_dir_all(&gone).unwrap();
    let o = una(&["experiment", "--config", cfg_s, "--collect", out_s]);
    assert_clean_error(&o, "1 of the 2 runs of the experiment file have not finished: t1-straight/una-sac-moment/s1");
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    let head: String = report.lines().take(3).collect::<Vec<_>>().join("\n");
    assert!(head.contains("**Incomplete: 1 run(s)") && head.contains("t1-straight/una-sac-moment/s1"), "{head}");
    ok(&una(&["experiment", "--config", cfg_s, "--collect", out_s, "--allow-missing"]));
    // An array task of an experiment file changed since the array was
    // emitted refuses to run, the record as it was.
    std::fs::write(&cfg, TINY.replace("steps = 900", "steps = 1000")).unwrap();
    let o = una(&["experiment", "--config", cfg_s, "--out", out_s, "--run-index", "0"]);
    assert_clean_error(&o, "made for other settings than this array task's");
    assert_eq!(stamp(&record), before);
}

fn assert_clean_error(o: &Output, needle: &str) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "expected failure: {err}");
    assert!(!err.contains("panicked"), "panicked: {err}");
    let last = err.trim_end().lines().last().unwrap_or("");
    assert!(last.starts_with("error:") && last.contains(needle), "'{needle}' not in: {err}");
}

#[test]
fn bad_experiment_input_is_a_clean_error() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x");
    let o = una(&["experiment", "--config", "no/such.toml", "--out", out.to_str().unwrap()]);
    assert_clean_error(&o, "no/such.toml");
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, TINY.replace("\"sac\", \"una-sac\"", "\"sac\", \"td3\"")).unwrap();
    assert_clean_error(&una(&["experiment", "--config", bad.to_str().unwrap(), "--out", out.to_str().unwrap()]), "td3");
    // Names only the assets know fail before anything is recorded or trained.
    for (from, to, want) in
        [("t1-straight", "t9-nowhere", "unknown scenario 't9-nowhere'"), ("\"steady\"", "\"nobody\"", "unknown driver 'nobody'")]
    {
        assert!(TINY.contains(from), "{from}");
        std::fs::write(&bad, TINY.replace(from, to)).unwrap();
        assert_clean_error(&una(&["experiment", "--config", bad.to_str().unwrap(), "--out", out.to_str().unwrap()]), want);
        assert!(!out.join("prep").exists(), "nothing recorded for {to}");
    }
    // Trust out of range is refused with the file's name.
    std::fs::write(&bad, TINY.replace("\n[quick]", "trust = -1.0\n\n[quick]")).unwrap();
    assert_clean_error(&una(&["experiment", "--config", bad.to_str().unwrap(), "--out", out.to_str().unwrap()]), "trust κ = -1 must be");
    std::fs::write(&bad, "name = [").unwrap();
    assert_clean_error(&una(&["experiment", "--config", bad.to_str().unwrap(), "--out", out.to_str().unwrap()]), "bad.toml");
    let empty = dir.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    assert_clean_error(&una(&["experiment", "--collect", empty.to_str().unwrap()]), "no finished runs");
    let cfg = dir.path().join("tiny.toml");
    std::fs::write(&cfg, TINY).unwrap();
    assert_clean_error(
        &una(&["experiment", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "--run-index", "7"]),
        "--run-index 7: the grid has 2 runs",
    );
    assert!(!out.exists(), "a bad option makes no experiment folder");
    let o = una(&["experiment", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "--jobs", "0"]);
    assert_clean_error(&o, "--jobs must be at least 1");
    assert!(!out.join("prep").exists(), "nothing recorded with --jobs 0");
    // A dataset given that is not one, on the command line or in the file
    // (relative to the file's folder), fails before anything is made.
    let _ = std::fs::remove_dir_all(&out);
    let o = una(&["experiment", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "--demos", "nowhere"]);
    assert_clean_error(&o, "--demos nowhere: not a dataset");
    std::fs::write(&bad, format!("demos = \"gone\"\n{TINY}")).unwrap();
    let o = una(&["experiment", "--config", bad.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_clean_error(&o, &format!("bad.toml: demos {}: not a dataset", dir.path().join("gone").display()));
    assert!(!out.exists(), "a bad dataset makes no experiment folder");
}

#[test]
fn an_experiment_on_a_given_dataset_fits_and_trains_on_it_and_a_recording_asked_for_later_starts_its_human_runs_over() {
    let dir = tempfile::tempdir().unwrap();
    let mine = dir.path().join("mine");
    // Drivers record into the dataset, as `una drive` would.
    let record = |drivers: &str, episodes: &str| {
        let into = mine.to_str().unwrap();
        ok(&una(&["record", "--headless", "--drivers", drivers, "--scenario", "t1-straight", "--episodes", episodes, "--out", into]));
    };
    record("steady,cautious", "2");
    let before = common::file_bytes(&mine);
    // The file names the dataset relative to its own folder.
    let cfg = dir.path().join("tiny.toml");
    let tiny = TINY.replace("steps = 900", "steps = 300");
    std::fs::write(&cfg, format!("demos = \"mine\"\n{tiny}")).unwrap();
    let out = dir.path().join("out");
    let o = una(&["experiment", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    ok(&o);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("demonstrations from") && !stderr.contains("recording"), "{stderr}");
    assert!(!out.join("prep/t1-straight/demos").exists(), "nothing recorded");
    assert_eq!(common::file_bytes(&mine), before, "the dataset given is only read");
    let canonical = std::fs::canonicalize(&mine).unwrap();
    let read_json = |p: PathBuf| -> serde_json::Value { serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap() };
    assert_eq!(read_json(out.join("experiment.json"))["config"]["demos"], canonical.to_str().unwrap());
    let (sac, una_sac) = (out.join("runs/t1-straight/sac-moment/s1"), out.join("runs/t1-straight/una-sac-moment/s1"));
    let training = read_json(una_sac.join("training.json"));
    assert_eq!(training["demos"], canonical.to_str().unwrap(), "{training}");
    assert!(training.get("demos_per_driver").is_none_or(serde_json::Value::is_null), "{training}");
    // The human model was fitted on the given dataset's two drivers (not
    // the five scripted ones), the run trained with it too.
    let human = read_json(out.join("prep/t1-straight/human/meta.json"));
    let mut drivers: Vec<&str> = human["drivers"].as_array().unwrap().iter().filter_map(serde_json::Value::as_str).collect();
    drivers.sort_unstable();
    assert_eq!(drivers, ["cautious", "steady"], "{human}");
    let run_config = std::fs::read_to_string(una_sac.join("config.json")).unwrap();
    assert!(run_config.contains(canonical.to_str().unwrap()), "{run_config}");
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains(&format!(
            "The human models were fitted on, and the corrections' human-model updates sampled, `{}` (4 episodes,",
            canonical.display()
        )),
        "{report}"
    );

    // The same file again: nothing to do.
    let o = una(&["experiment", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    ok(&o);
    assert!(String::from_utf8_lossy(&o.stderr).contains("2 runs: 2 finished, 0 to run"), "{}", String::from_utf8_lossy(&o.stderr));
    // A driver records more into the dataset: the human model is fitted
    // again on all of it, una-sac starts over, sac is kept.
    record("sporty", "1");
    let before = common::file_bytes(&mine);
    let o = una(&["experiment", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    ok(&o);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("other demonstrations asked for") && stderr.contains("2 runs: 1 finished, 1 to run"), "{stderr}");
    let human = read_json(out.join("prep/t1-straight/human/meta.json"));
    assert_eq!(human["drivers"].as_array().map(Vec::len), Some(3), "fitted on the new driver too: {human}");
    assert_eq!(read_json(una_sac.join("training.json"))["demos_version"]["episodes"], 5);
    assert!(out.join("replaced/runs/t1-straight/una-sac-moment/s1/1/done.json").is_file());
    // The scripted drivers' recording asked for instead: recorded, a new
    // human model (the one of the given dataset kept aside), una-sac over,
    // sac kept.
    std::fs::write(&cfg, &tiny).unwrap();
    let o = una(&["experiment", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    ok(&o);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("other demonstrations asked for") && stderr.contains("recording 1 demonstrations"), "{stderr}");
    assert!(stderr.contains("2 runs: 1 finished, 1 to run"), "{stderr}");
    assert!(out.join("replaced/prep/t1-straight/human/2/meta.json").is_file());
    assert!(out.join("replaced/runs/t1-straight/una-sac-moment/s1/2/done.json").is_file());
    assert!(read_json(una_sac.join("training.json")).get("demos").is_none(), "trained on the recording");
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("sampled, the scripted drivers' recordings, 1 per driver and task."), "{report}");
    assert!(sac.join("done.json").is_file());
    assert_eq!(common::file_bytes(&mine), before);
    // The experiment's own recording given as the dataset is refused: the
    // experiment would move it aside from under itself.
    let own = out.join("prep/t1-straight/demos");
    let o = una(&["experiment", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "--demos", own.to_str().unwrap()]);
    assert_clean_error(&o, "inside the experiment folder");
    assert!(own.join("meta/info.json").is_file(), "left where it was");
    // A job array of the grid on the dataset passes it to every task.
    let array = dir.path().join("array");
    let given = ["experiment", "--config", cfg.to_str().unwrap(), "--demos", mine.to_str().unwrap()];
    ok(&una(&[&given[..], &["--emit", "slurm", "--out", array.to_str().unwrap()]].concat()));
    let script = std::fs::read_to_string(array.join("slurm/array.sbatch")).unwrap();
    assert!(script.contains(&format!("--demos '{}'", canonical.display())), "{script}");
}
