//! The viewer a recording streams to besides its file: none, one this process
//! starts, or one already running, checked before any work.

use crate::error::RunError;

/// Where a recording streams besides its file.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum Viewer {
    /// Only the file.
    #[default]
    None,
    /// Start a Rerun viewer (the `rerun` binary on `PATH`) and stream to it.
    Spawn,
    /// Stream to a running viewer at this gRPC URL
    /// (`rerun+http://127.0.0.1:9876/proxy` is the viewer's default).
    Connect(String),
}

/// The default URL of a local Rerun viewer.
pub const DEFAULT_VIEWER_URL: &str = "rerun+http://127.0.0.1:9876/proxy";

/// Starts a Rerun viewer for [`Viewer::Spawn`] (once per process is enough: later
/// recordings connect to the same viewer).
pub fn spawn_viewer() -> Result<(), RunError> {
    match rerun::spawn(&rerun::SpawnOptions::default()) {
        Ok(_) => Ok(()),
        Err(e) => Err(RunError::Record(format!(
            "--spawn: cannot start the Rerun viewer ({e}); install it with `pip install rerun-sdk==0.36.3` \
             (the `rerun` binary must be on PATH; `cargo xtask reproduce` does this), or leave --spawn out \
             and open the recording later with `cargo xtask viewer <run>/recording.rrd`"
        ))),
    }
}

/// Checks that a viewer listens at a `rerun+http://host:port/…` URL (for
/// `--connect`), so that a missing viewer is an error before training, not a
/// stalled stream after it.
pub fn check_viewer(url: &str) -> Result<(), RunError> {
    let rest = url
        .split_once("://")
        .map(|(_, r)| r)
        .ok_or_else(|| RunError::Record(format!("--connect: `{url}` is not a URL such as {DEFAULT_VIEWER_URL}")))?;
    let authority = rest.split('/').next().unwrap_or(rest);
    let addrs: Vec<std::net::SocketAddr> = std::net::ToSocketAddrs::to_socket_addrs(authority)
        .map_err(|e| RunError::Record(format!("--connect: cannot resolve `{authority}` of `{url}` (expected host:port, as in {DEFAULT_VIEWER_URL}): {e}")))?
        .collect();
    let timeout = std::time::Duration::from_secs(2);
    if addrs.iter().any(|a| std::net::TcpStream::connect_timeout(a, timeout).is_ok()) {
        Ok(())
    } else {
        Err(RunError::Record(format!(
            "--connect: no Rerun viewer listens at {url}; start one (`cargo xtask viewer`), or use --spawn"
        )))
    }
}
