//! The `una` binary: logging, argument parsing, dispatch, exit code.

use std::io::Write as _;
use std::process::ExitCode;

/// glibc's malloc settings for training: by default it hands large freed
/// blocks (the tensors of one gradient update, 0.25–3 MB each) back to the
/// kernel and faults fresh pages in for the next update — measured, a quarter
/// of a training step spent in the kernel (`docs/benchmarks.md`, "Methods").
/// These keep them in the process: blocks below 32 MB come from the heap, and
/// up to 256 MB of free heap is kept.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const MALLOC_TUNABLES: &str = "glibc.malloc.mmap_threshold=33554432:glibc.malloc.trim_threshold=268435456:glibc.malloc.top_pad=67108864";

/// Where `XDG_RUNTIME_DIR` is not set (a container, CI, a service), the
/// Wayland client library under Mesa's Vulkan and EGL drivers prints "error:
/// XDG_RUNTIME_DIR is invalid or not set in the environment." twice whenever
/// a graphics adapter is opened, which reads as a failure of `una`. As the
/// XDG base-directory specification asks of an application then, the binary
/// uses a private replacement: `$TMPDIR/una-runtime-UID`, mode 0700 and this
/// user's own. `None` where the variable is set, or no such folder can be had.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn private_runtime_dir() -> Option<std::path::PathBuf> {
    use std::os::unix::fs::{DirBuilderExt, MetadataExt};
    if std::env::var_os("XDG_RUNTIME_DIR").is_some() {
        return None;
    }
    let uid = rustix::process::getuid().as_raw();
    let dir = std::env::temp_dir().join(format!("una-runtime-{uid}"));
    if let Err(e) = std::fs::DirBuilder::new().mode(0o700).create(&dir)
        && e.kind() != std::io::ErrorKind::AlreadyExists
    {
        return None;
    }
    let meta = std::fs::symlink_metadata(&dir).ok()?;
    (meta.is_dir() && meta.uid() == uid && meta.mode() & 0o777 == 0o700).then_some(dir)
}

/// glibc reads its tunables only when a process starts, so the binary runs
/// itself again, once, with [`MALLOC_TUNABLES`] set (the same process: `exec`
/// keeps its id, arguments and open files), and with the
/// [`private_runtime_dir`] where it lacks one. A `GLIBC_TUNABLES` or
/// `XDG_RUNTIME_DIR` of the user's own is left alone, and where `exec` fails
/// the run goes on as it is.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn reexec_tuned() {
    use std::os::unix::process::CommandExt;
    let tune = std::env::var_os("GLIBC_TUNABLES").is_none();
    let runtime = private_runtime_dir();
    if !tune && runtime.is_none() {
        return;
    }
    let mut args = std::env::args_os();
    let arg0 = args.next().unwrap_or_default();
    let mut cmd = std::process::Command::new("/proc/self/exe");
    cmd.arg0(arg0).args(args);
    if tune {
        cmd.env("GLIBC_TUNABLES", MALLOC_TUNABLES);
    }
    if let Some(dir) = runtime {
        cmd.env("XDG_RUNTIME_DIR", dir);
    }
    // Returns only when it failed.
    let _ = cmd.exec();
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn reexec_tuned() {}

/// The exit status a failed print ends the process with (0: none failed).
static PRINT_FAILED: std::sync::atomic::AtomicU8 = std::sync::atomic::AtomicU8::new(0);

/// A failed write to standard output or error (a full disk behind a
/// redirect, a closed pipe) ends the process with one `error:` line and
/// exit status 1 instead of a panic's message; a closed pipe (`una … | head`)
/// ends it quietly, with the status a process killed by SIGPIPE has (141).
/// Print macros panic on such a failure: the hook says so and notes the
/// status, and the panic unwinds as any does, so that what is held is let
/// go on the way (a wheel's force set to zero, its autocentre put back,
/// locks released) before [`main`] returns the status.
fn exit_cleanly_on_failed_prints() {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let payload = info.payload();
        let msg = payload.downcast_ref::<String>().map(String::as_str).or_else(|| payload.downcast_ref::<&str>().copied()).unwrap_or("");
        if let Some(rest) = msg.strip_prefix("failed printing to ") {
            if rest.contains("Broken pipe") || rest.contains("os error 32") {
                PRINT_FAILED.store(141, std::sync::atomic::Ordering::SeqCst);
                return;
            }
            let (stream, why) = rest.split_once(": ").unwrap_or((rest, ""));
            let stream = if stream == "stdout" { "standard output" } else { "standard error" };
            if PRINT_FAILED.swap(1, std::sync::atomic::Ordering::SeqCst) == 0 {
                // Standard error may be what failed: then nothing more can be said.
                let _ = writeln!(std::io::stderr(), "error: cannot write to {stream}: {why}");
            }
            return;
        }
        default(info);
    }));
}

/// A write past the file-size limit (`ulimit -f`) is an error like a full
/// disk's ("File too large"), said in one line, not a SIGXFSZ that kills
/// the process with a core dump.
fn catch_file_size_signal() {
    let seen = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let _ = signal_hook::flag::register(signal_hook::consts::SIGXFSZ, seen);
}

fn main() -> ExitCode {
    reexec_tuned();
    exit_cleanly_on_failed_prints();
    catch_file_size_signal();
    let cli = una::cli::parse_from(std::env::args_os()).unwrap_or_else(|e| e.exit());
    let level = match cli.verbose {
        0 => "warn",
        1 => "info",
        _ => "debug",
    };
    // winit warns about every X server without a desktop's settings (Xvfb:
    // "error setting XSETTINGS", a "certifiably insane" 0 mm screen): noise
    // unless more output was asked for.
    let winit = if cli.verbose == 0 { "error" } else { level };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| {
        tracing_subscriber::EnvFilter::new(format!("{level},wgpu=warn,wgpu_core=warn,wgpu_hal=warn,naga=warn,winit={winit}"))
    });
    tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).init();
    let run = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| una::cli::run(cli)));
    let failed_print = PRINT_FAILED.load(std::sync::atomic::Ordering::SeqCst);
    if failed_print != 0 {
        return ExitCode::from(failed_print);
    }
    match run {
        Ok(Ok(())) => ExitCode::SUCCESS,
        Ok(Err(e)) => {
            let msg = format!("{e:#}").replace('\n', " ");
            eprintln!("error: {msg}");
            ExitCode::FAILURE
        }
        Err(panic) => std::panic::resume_unwind(panic),
    }
}
