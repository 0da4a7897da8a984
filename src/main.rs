//! The `una` binary: logging, argument parsing, dispatch, exit code.

use std::process::ExitCode;

use clap::Parser;

/// glibc's malloc settings for training: by default it hands large freed
/// blocks (the tensors of one gradient update, 0.25–3 MB each) back to the
/// kernel and faults fresh pages in for the next update — measured, a quarter
/// of a training step spent in the kernel (`docs/benchmarks.md`, "Methods").
/// These keep them in the process: blocks below 32 MB come from the heap, and
/// up to 256 MB of free heap is kept.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const MALLOC_TUNABLES: &str = "glibc.malloc.mmap_threshold=33554432:glibc.malloc.trim_threshold=268435456:glibc.malloc.top_pad=67108864";

/// glibc reads its tunables only when a process starts, so the binary runs
/// itself again, once, with [`MALLOC_TUNABLES`] set (the same process: `exec`
/// keeps its id, arguments and open files). A `GLIBC_TUNABLES` of the user's
/// own is left alone, and where `exec` fails the run goes on as it is.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn tune_malloc() {
    use std::os::unix::process::CommandExt;
    if std::env::var_os("GLIBC_TUNABLES").is_some() {
        return;
    }
    let mut args = std::env::args_os();
    let arg0 = args.next().unwrap_or_default();
    // Returns only when it failed.
    let _ = std::process::Command::new("/proc/self/exe").arg0(arg0).args(args).env("GLIBC_TUNABLES", MALLOC_TUNABLES).exec();
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn tune_malloc() {}

fn main() -> ExitCode {
    tune_malloc();
    let cli = una::cli::Cli::parse();
    let level = match cli.verbose {
        0 => "warn",
        1 => "info",
        _ => "debug",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(format!("{level},wgpu=warn,wgpu_core=warn,wgpu_hal=warn,naga=warn")));
    tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).init();
    match una::cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let msg = format!("{e:#}").replace('\n', " ");
            eprintln!("error: {msg}");
            ExitCode::FAILURE
        }
    }
}
