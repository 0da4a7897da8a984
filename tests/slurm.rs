//! The experiment's job array on a real Slurm: a one-node cluster from
//! Debian's packages (slurmctld, slurmd, munge) started in a scratch
//! folder, the `--quick` grid's array submitted to it and waited for, and
//! `--collect` counting every run. Ignored: it needs root and the packages
//! (`sudo apt-get install slurm-wlm munge`); run it with
//! `sudo -E cargo test --test slurm -- --ignored` (README, "Experiments").

#![allow(clippy::expect_used, clippy::unwrap_used)] // test code: a failed expect is a failed test

mod common;

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The daemons of the scratch cluster, ended when the test ends.
struct Cluster(Vec<Child>);

impl Drop for Cluster {
    /// SIGTERM first, so that slurmctld ends its helper (slurmscriptd)
    /// too; SIGKILL for a daemon still there after 10 s.
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = Command::new("kill").arg("-TERM").arg(c.id().to_string()).status();
        }
        let start = Instant::now();
        for c in &mut self.0 {
            while c.try_wait().ok().flatten().is_none() && start.elapsed() < Duration::from_secs(10) {
                std::thread::sleep(Duration::from_millis(100));
            }
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn run(cmd: &mut Command) -> std::process::Output {
    let o = cmd.output().unwrap();
    assert!(o.status.success(), "{cmd:?}: {}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    o
}

/// This machine's memory, MB, as Slurm counts it.
fn memory_mb() -> u64 {
    let info = std::fs::read_to_string("/proc/meminfo").unwrap();
    let kb: u64 = info.lines().find_map(|l| l.strip_prefix("MemTotal:")).unwrap().trim().trim_end_matches(" kB").trim().parse().unwrap();
    kb / 1024
}

/// A one-node cluster configured in `dir`: its `slurm.conf`, munge running,
/// slurmctld and slurmd started, the node idle.
fn start_cluster(dir: &Path) -> Cluster {
    for tool in ["slurmctld", "slurmd", "sbatch", "sinfo", "munged", "munge"] {
        assert!(
            Command::new("sh").arg("-c").arg(format!("command -v {tool}")).output().unwrap().status.success(),
            "{tool} is missing: sudo apt-get install slurm-wlm munge"
        );
    }
    let host = String::from_utf8(run(Command::new("hostname").arg("-s")).stdout).unwrap().trim().to_owned();
    let cpus = std::thread::available_parallelism().map_or(1, usize::from);
    let d = dir.display();
    let conf = format!(
        "ClusterName=una\nSlurmctldHost={host}\nAuthType=auth/munge\nProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\n\
         JobAcctGatherType=jobacct_gather/none\nSchedulerType=sched/backfill\nSelectType=select/cons_tres\nSelectTypeParameters=CR_CPU\n\
         SlurmUser=root\nSlurmdUser=root\nStateSaveLocation={d}/state\nSlurmdSpoolDir={d}/spool\nSlurmctldPidFile={d}/ctld.pid\n\
         SlurmdPidFile={d}/d.pid\nSlurmctldLogFile={d}/ctld.log\nSlurmdLogFile={d}/d.log\nSlurmctldPort=16817\nSlurmdPort=16818\n\
         ReturnToService=2\nMpiDefault=none\nNodeName={host} CPUs={cpus} RealMemory={} State=UNKNOWN\n\
         PartitionName=una Nodes={host} Default=YES MaxTime=INFINITE State=UP\n",
        memory_mb() * 9 / 10
    );
    for sub in ["state", "spool"] {
        std::fs::create_dir_all(dir.join(sub)).unwrap();
    }
    std::fs::write(dir.join("slurm.conf"), conf).unwrap();
    if !Command::new("sh").arg("-c").arg("munge -n | unmunge").output().unwrap().status.success() {
        std::fs::create_dir_all("/run/munge").unwrap();
        run(Command::new("chown").args(["munge:munge", "/run/munge"]));
        run(Command::new("runuser").args(["-u", "munge", "--", "munged"]));
    }
    let conf = dir.join("slurm.conf");
    let daemon =
        |name: &str| Command::new(name).arg("-D").arg("-f").arg(&conf).stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
    let cluster = Cluster(vec![daemon("slurmctld"), daemon("slurmd")]);
    let start = Instant::now();
    loop {
        let o = Command::new("sinfo").args(["-h", "-o", "%t"]).env("SLURM_CONF", &conf).output().unwrap();
        if String::from_utf8_lossy(&o.stdout).trim() == "idle" {
            return cluster;
        }
        assert!(start.elapsed() < Duration::from_secs(60), "the node did not come up: {}", String::from_utf8_lossy(&o.stderr));
        std::thread::sleep(Duration::from_millis(500));
    }
}

#[test]
#[ignore = "needs root and Debian's slurm-wlm and munge (see the README)"]
fn the_quick_array_runs_on_a_one_node_slurm_to_a_complete_report() {
    let dir = tempfile::tempdir().unwrap();
    let _cluster = start_cluster(dir.path());
    let conf = dir.path().join("slurm.conf");
    let out = dir.path().join("quick");
    let una = |args: &[&str]| common::una_command(args, dir.path()).output().unwrap();
    let o = una(&["experiment", "--quick", "--emit", "slurm", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    run(Command::new("sbatch").arg("--wait").arg(out.join("slurm/array.sbatch")).env("SLURM_CONF", &conf));
    // Every task ended well, and the report counts every run.
    let logs: Vec<_> = std::fs::read_dir(out.join("slurm/logs")).unwrap().map(|e| e.unwrap().path()).collect();
    assert_eq!(logs.len(), 48, "one log per array task");
    for log in &logs {
        let text = std::fs::read_to_string(log).unwrap();
        assert!(!text.contains("error:"), "{}: {text}", log.display());
    }
    let o = una(&["experiment", "--quick", "--collect", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("24 main-grid runs") && report.contains("and 24 estimator-study runs"), "{report}");
    assert!(!report.contains("Incomplete"), "{report}");
    // A run deleted before collecting is named, and fails the collection.
    let gone = out.join("runs/t2-curve/sac-moment/s2");
    assert!(gone.join("done.json").is_file());
    std::fs::remove_dir_all(&gone).unwrap();
    let o = una(&["experiment", "--quick", "--collect", out.to_str().unwrap()]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("t2-curve/sac-moment/s2"), "{o:?}");
}
