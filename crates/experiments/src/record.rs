//! Rerun recordings of a run: the scene, training scalars on an `update`
//! timeline, and the evaluation visitations on a `step` timeline.
//!
//! Entities (all positions in the unit square of the box world):
//!
//! | entity | archetype | timeline |
//! |---|---|---|
//! | `world/u` | `Image`, the `U` heat map, one pixel per grid cell, scaled into `[0, 1]²` | static |
//! | `world/level_set`, `world/band` | `LineStrips2D` | static |
//! | `world/field` | `Arrows2D`, the shaping field `F(s)` (vector-field designs only) | static |
//! | `world/goal` | `LineStrips2D`, the goal disc (goal-directed only) | static |
//! | `world/eval/<dynamics>/episode-<k>` | `Points2D`, the agent's state | `step` |
//! | `world/eval/<dynamics>/episode-<k>/path` | `LineStrips2D`, the whole episode | static |
//! | `train/<scalar>` | `Scalars`: `critic_loss`, `actor_loss`, `alpha`, `entropy`, `q_mean` | `update` |
//! | `eval/<metric>` | `Scalars`: the metrics summary of each training evaluation | `update` |
//!
//! Rerun's 2-D views draw `y` downwards, as images are, so the viewer shows the
//! PNG figures mirrored top to bottom.
//!
//! A recording always goes to a file, written under a temporary name next to it
//! and moved into place when [`Recorder::finish`] has flushed it (an interrupted
//! run leaves no file that looks complete); it can stream to a viewer at the same
//! time. All logging happens
//! on the caller's thread (`set_time` is per thread).

use std::path::{Path, PathBuf};

use tempfile::TempPath;

use glam::Vec2;
use plotters::style::colors::colormaps::{ColorMap, ViridisRGB};
use rerun::RecordingStream;
use rerun::sink::{FileSink, GrpcSink, LogSink};
use sac_flow::UpdateStats;

use crate::metrics::Summary;
use crate::scene::{Scene, drawn_points};
use crate::train::{EvalPoint, RunError};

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

/// The application id of every frontier recording.
pub const APPLICATION_ID: &str = "frontier";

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

/// Writes a run's recording.
pub struct Recorder {
    rec: RecordingStream,
    /// `(temporary file, final file)` for file-backed recordings.
    file: Option<(TempPath, PathBuf)>,
    /// Whether a viewer receives the stream too.
    streaming: bool,
}

impl Recorder {
    /// A recording named `name` saved to `path` (through a temporary file next to
    /// it) and streamed to `viewer`. With [`Viewer::Spawn`], call [`spawn_viewer`]
    /// first.
    pub fn create(name: &str, path: &Path, viewer: &Viewer) -> Result<Self, RunError> {
        let tmp = crate::rundir::temporary_next_to(path)?;
        let file: Box<dyn LogSink> = Box::new(
            FileSink::new(&*tmp)
                .map_err(|e| RunError::Record(format!("cannot write the recording {}: {e}", tmp.display())))?,
        );
        let mut sinks = vec![file];
        let url = match viewer {
            Viewer::None => None,
            Viewer::Spawn => Some(DEFAULT_VIEWER_URL.to_string()),
            Viewer::Connect(url) => Some(url.clone()),
        };
        if let Some(url) = url {
            let uri = url.parse().map_err(|e| {
                RunError::Record(format!(
                    "--connect: `{url}` is not a Rerun gRPC URL such as {DEFAULT_VIEWER_URL}: {e}"
                ))
            })?;
            sinks.push(Box::new(GrpcSink::new(uri)));
        }
        let streaming = sinks.len() > 1;
        let rec = rerun::RecordingStreamBuilder::new(APPLICATION_ID).recording_name(name).set_sinks(sinks)?;
        Ok(Self { rec, file: Some((tmp, path.to_path_buf())), streaming })
    }

    /// A recorder over any stream (for example `RecordingStreamBuilder::memory`).
    pub fn from_stream(rec: RecordingStream) -> Self {
        Self { rec, file: None, streaming: false }
    }

    /// The underlying stream.
    pub fn stream(&self) -> &RecordingStream {
        &self.rec
    }

    /// Logs the static scene: heat map, level set, band, field arrows and goal.
    pub fn scene(&self, scene: &Scene) -> Result<(), RunError> {
        let n = scene.resolution;
        let top = scene.heat_max.max(f32::MIN_POSITIVE);
        let mut rgb = Vec::with_capacity(3 * n * n);
        for &u in &scene.heat {
            let c = ViridisRGB.get_color_normalized(u, 0.0, top);
            rgb.extend_from_slice(&[c.0, c.1, c.2]);
        }
        let r = &self.rec;
        let res = u32::try_from(n).map_err(|_| RunError::Record("heat map resolution overflows u32".into()))?;
        r.log_static("world/u", &rerun::Image::from_rgb24(rgb, [res, res]))?;
        r.log_static("world/u", &rerun::Transform3D::from_scale([1.0 / n as f32, 1.0 / n as f32, 1.0]))?;
        let strips = |p: &[oracle::Polyline]| {
            p.iter().map(|c| drawn_points(c).into_iter().map(|v| [v.x, v.y]).collect::<Vec<_>>()).collect::<Vec<_>>()
        };
        r.log_static(
            "world/level_set",
            &rerun::LineStrips2D::new(strips(&scene.level_set))
                .with_colors([rerun::Color::from_rgb(255, 255, 255)])
                .with_radii([0.003]),
        )?;
        r.log_static(
            "world/band",
            &rerun::LineStrips2D::new(strips(&scene.band_edges))
                .with_colors([rerun::Color::from_rgb(200, 200, 200)])
                .with_radii([0.0015]),
        )?;
        if !scene.arrows.is_empty() {
            let arrows = rerun::Arrows2D::from_vectors(scene.arrows.iter().map(|(_, f)| [f.x, f.y]))
                .with_origins(scene.arrows.iter().map(|(s, _)| [s.x, s.y]))
                .with_colors([rerun::Color::from_rgb(255, 160, 60)]);
            r.log_static("world/field", &arrows)?;
        }
        if let Some(goal) = scene.goal_outline(64) {
            r.log_static(
                "world/goal",
                &rerun::LineStrips2D::new([goal.into_iter().map(|v| [v.x, v.y]).collect::<Vec<_>>()])
                    .with_colors([rerun::Color::from_rgb(60, 220, 60)]),
            )?;
        }
        Ok(())
    }

    /// Logs training scalars at `updates` (means since the last call).
    pub fn training(&self, updates: u64, stats: &UpdateStats) -> Result<(), RunError> {
        self.rec.set_time_sequence("update", updates as i64);
        for (name, x) in [
            ("critic_loss", stats.critic_loss),
            ("actor_loss", stats.actor_loss),
            ("alpha", stats.alpha),
            ("entropy", stats.entropy),
            ("q_mean", stats.q_mean),
        ] {
            self.rec.log(format!("train/{name}"), &rerun::Scalars::single(x))?;
        }
        Ok(())
    }

    /// Logs a training evaluation's summary at its update count.
    pub fn eval_point(&self, p: &EvalPoint) -> Result<(), RunError> {
        self.rec.set_time_sequence("update", p.updates as i64);
        for (name, x) in summary_scalars(&p.summary) {
            self.rec.log(format!("eval/{name}"), &rerun::Scalars::single(x))?;
        }
        Ok(())
    }

    /// Logs the visited states of each evaluation episode on `dynamics`
    /// (`simulator` or `real`): one point per step on the `step` timeline, and the
    /// whole path statically.
    pub fn evaluation(&self, dynamics: &str, states: &[Vec<Vec2>]) -> Result<(), RunError> {
        // Only the `step` timeline: not the `update` of the last training scalar.
        self.rec.reset_time();
        for (k, episode) in states.iter().enumerate() {
            let path = format!("world/eval/{dynamics}/episode-{k}");
            self.rec.log_static(
                format!("{path}/path"),
                &rerun::LineStrips2D::new([episode.iter().map(|v| [v.x, v.y]).collect::<Vec<_>>()]).with_radii([0.002]),
            )?;
            for (t, s) in episode.iter().enumerate() {
                self.rec.set_time_sequence("step", t as i64);
                self.rec.log(path.as_str(), &rerun::Points2D::new([[s.x, s.y]]).with_radii([0.008]))?;
            }
        }
        self.rec.reset_time();
        Ok(())
    }

    /// Flushes the recording and, for a file, moves it into place. A failed flush
    /// is an error and the file stays unfinished (under its temporary name, which
    /// is removed), unless a viewer was attached too: then the failure may be the
    /// viewer's having gone away, and the recording is kept. Returns the warning
    /// for the caller to show, if there is one.
    pub fn finish(self) -> Result<Option<String>, RunError> {
        let mut warning = None;
        if let Err(e) = self.rec.flush_blocking() {
            if !self.streaming {
                return Err(RunError::Record(format!("the recording could not be flushed to its file: {e}")));
            }
            warning = Some(format!("the Rerun viewer may have missed part of the recording ({e})"));
        }
        let Self { rec, file, .. } = self;
        // The file's footer is written when the last handle to the stream goes.
        drop(rec);
        if let Some((tmp, path)) = file {
            crate::rundir::persist(tmp, &path)?;
        }
        Ok(warning)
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

/// The scalar metrics of a summary worth plotting over training, by name;
/// undefined ones (`None`) are left out.
pub fn summary_scalars(s: &Summary) -> Vec<(&'static str, f64)> {
    let mut v = vec![
        ("coverage", s.coverage),
        ("unsafe_rate", s.unsafe_rate),
        ("success_rate", s.success_rate),
        ("in_band_before_goal", s.in_band_before_goal),
    ];
    for (name, x) in [
        ("tangential_speed_abs", s.tangential_speed_abs),
        ("parking_index", s.parking_index),
        ("steps_to_goal", s.steps_to_goal),
    ] {
        if let Some(x) = x {
            v.push((name, x));
        }
    }
    v
}
