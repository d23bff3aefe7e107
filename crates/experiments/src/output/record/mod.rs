//! Rerun recordings of a run, with the layout they open in.
//!
//! Every recording carries a blueprint, so that opening the file (or streaming
//! with `--spawn` / `--connect`) shows, without a click and on the `update`
//! timeline at its end:
//!
//! - **world**: the `U` heat map, the level set `U = U_mid` (white, on top), the band
//!   edges (grey), the shaping field (orange arrows, vector-field designs only),
//!   the goal (green, goal-directed only) and the final evaluation episodes,
//!   simulator in magenta and "real" dynamics in cyan;
//! - **visitation**: the visited-state density of every evaluation during training
//!   (simulator) and of the final one on each dynamics, on the `update` timeline:
//!   scrubbing it shows where the frozen policy spends its time as training goes;
//! - time series of the training scalars and of the scenario's own metrics.
//!
//! The 2-D views are in the paper's orientation, `y` up as in the PNG figures:
//! the entity `world` carries the flip `y ↦ 1 − y`, so everything below it is
//! logged in the box world's own coordinates (what hovering shows).
//!
//! | entity | archetype | timeline |
//! |---|---|---|
//! | `world/u` | `Image`, the `U` heat map, one pixel per grid cell, scaled into `[0, 1]²` | static |
//! | `world/level_set`, `world/band` | `LineStrips2D` | static |
//! | `world/field` | `Arrows2D`, the shaping field `F(s)` (vector-field designs only) | static |
//! | `world/goal` | `LineStrips2D`, the goal disc (goal-directed only) | static |
//! | `world/eval/<dynamics>` | `LineStrips2D`, the final evaluation's episodes | `update` |
//! | `world/eval/<dynamics>/agents` | `Points2D`, every episode's state at each step | `step` |
//! | `visitation/<dynamics>` | `Image`, visited-state density (share of steps per cell) | `update` |
//! | `visitation/box` | `LineStrips2D`, the edge of the box | static |
//! | `train/<scalar>` | `Scalars`: `critic_loss`, `actor_loss`, `alpha`, `entropy`, `q_mean` | `update` |
//! | `eval/<metric>` | `Scalars`: the scenario's metrics at each training evaluation | `update` |
//!
//! A recording always goes to a file, written under a temporary name next to it
//! and moved into place when [`Recorder::finish`] has flushed it (an interrupted
//! run leaves no file that looks complete); it can stream to a viewer at the same
//! time. A viewer that goes away mid-run costs only its own stream: training
//! goes on and the file keeps everything. All logging happens on the caller's
//! thread (`set_time` is per thread).

use std::path::{Path, PathBuf};

use glam::Vec2;
use plotters::style::colors::colormaps::{ColorMap, ViridisRGB};
use rerun::RecordingStream;
use rerun::blueprint::components::{PanelState, PlayState};
use rerun::blueprint::{
    Blueprint, BlueprintPanel, ContainerLike, Horizontal, SelectionPanel, Spatial2DView, TimePanel, TimeSeriesView,
    Vertical,
};
use rerun::sink::{FileSink, GrpcSink, LogSink};
use sac_flow::UpdateStats;
use serde::{Deserialize, Serialize};
use tempfile::TempPath;

use crate::metrics::{Metric, Scenario, Summary, Unit};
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

/// The colour of the evaluation episodes on the simulator (magenta).
pub const SIMULATOR_COLOR: [u8; 3] = [235, 60, 200];
/// The colour of the evaluation episodes on the "real" dynamics (cyan).
pub const REAL_COLOR: [u8; 3] = [60, 210, 255];
/// The colour of the level set (white).
pub const LEVEL_SET_COLOR: [u8; 3] = [255, 255, 255];

/// Cells per axis of the visitation images.
pub const VISITATION_CELLS: usize = 64;

/// The dynamics an evaluation ran on, as named in entity paths.
const DYNAMICS: [&str; 2] = ["simulator", "real"];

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

/// What a recording logged during training, kept so that a run continued from a
/// checkpoint can write a recording that holds all of it: the mean training
/// statistics and, for each training evaluation, its metrics and the
/// simulator's visited-state density ([`visit_density`], [`VISITATION_CELLS`]²).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecordHistory {
    /// `(updates, statistics)`.
    pub stats: Vec<(u64, UpdateStats)>,
    /// `(evaluation, density)`.
    pub evals: Vec<(EvalPoint, Vec<f32>)>,
}

/// Writes a run's recording.
pub struct Recorder {
    rec: RecordingStream,
    /// `(temporary file, final file)` for file-backed recordings.
    file: Option<(TempPath, PathBuf)>,
    /// Whether a viewer receives the stream too.
    streaming: bool,
    /// The scenario: which metrics it charts.
    scenario: Scenario,
}

impl Recorder {
    /// A recording named `name` of a run whose static picture is `scene`, saved to
    /// `path` (through a temporary file next to it) and streamed to `viewer`. It
    /// starts with the blueprint and the scene. With [`Viewer::Spawn`], call
    /// [`spawn_viewer`] first.
    pub fn create(name: &str, path: &Path, viewer: &Viewer, scene: &Scene) -> Result<Self, RunError> {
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
        let recorder = Self { rec, file: Some((tmp, path.to_path_buf())), streaming, scenario: scene.scenario };
        recorder.start(scene)
    }

    /// A recorder over any stream (for example `RecordingStreamBuilder::memory`),
    /// started like [`Recorder::create`]'s.
    pub fn from_stream(rec: RecordingStream, scene: &Scene) -> Result<Self, RunError> {
        Self { rec, file: None, streaming: false, scenario: scene.scenario }.start(scene)
    }

    /// The underlying stream.
    pub fn stream(&self) -> &RecordingStream {
        &self.rec
    }

    /// Sends the blueprint and logs the static scene.
    fn start(self, scene: &Scene) -> Result<Self, RunError> {
        send_blueprint(&self.rec, self.scenario)?;
        self.scene(scene)?;
        Ok(self)
    }

    /// Logs the static scene: heat map, level set, band, field arrows and goal.
    fn scene(&self, scene: &Scene) -> Result<(), RunError> {
        let r = &self.rec;
        // The paper's orientation: `y` up.
        for root in ["world", "visitation"] {
            r.log_static(root, &rerun::Transform3D::from_translation_scale([0.0, 1.0, 0.0], [1.0, -1.0, 1.0]))?;
        }
        let top = scene.heat_max.max(f32::MIN_POSITIVE);
        let rgb: Vec<u8> = scene
            .heat
            .iter()
            .flat_map(|&u| {
                let c = ViridisRGB.get_color_normalized(u, 0.0, top);
                [c.0, c.1, c.2]
            })
            .collect();
        log_unit_image(r, "world/u", scene.resolution, rerun::Image::from_rgb24(rgb, side(scene.resolution)?), false)?;
        let strips = |p: &[oracle::Polyline]| p.iter().map(|c| to_points(&drawn_points(c))).collect::<Vec<_>>();
        r.log_static(
            "world/level_set",
            &rerun::LineStrips2D::new(strips(&scene.level_set))
                .with_colors([color(LEVEL_SET_COLOR)])
                .with_radii([0.0012])
                .with_draw_order(50.0),
        )?;
        r.log_static(
            "world/band",
            &rerun::LineStrips2D::new(strips(&scene.band_edges))
                .with_colors([rerun::Color::from_rgb(170, 170, 170)])
                .with_radii([0.0015])
                .with_draw_order(29.0),
        )?;
        if !scene.arrows.is_empty() {
            let arrows = rerun::Arrows2D::from_vectors(scene.arrows.iter().map(|(_, f)| [f.x, f.y]))
                .with_origins(scene.arrows.iter().map(|(s, _)| [s.x, s.y]))
                .with_colors([rerun::Color::from_rgb(255, 160, 60)])
                .with_draw_order(20.0);
            r.log_static("world/field", &arrows)?;
        }
        // The box's edge, for the visitation views (which have no heat map).
        r.log_static(
            "visitation/box",
            &rerun::LineStrips2D::new([[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.0, 0.0]]])
                .with_colors([rerun::Color::from_rgb(90, 90, 90)])
                .with_radii([0.002]),
        )?;
        if let Some(goal) = scene.goal_outline(64) {
            r.log_static(
                "world/goal",
                &rerun::LineStrips2D::new([to_points(&goal)])
                    .with_colors([rerun::Color::from_rgb(60, 220, 60)])
                    .with_radii([0.003])
                    .with_draw_order(31.0),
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

    /// Logs a training evaluation at its update count: the scenario's metrics and
    /// the simulator visitation of `states` (each episode's visited states).
    pub fn eval_point(&self, p: &EvalPoint, states: &[Vec<Vec2>]) -> Result<(), RunError> {
        self.eval_density(p, &visit_density(states, VISITATION_CELLS))
    }

    /// [`Recorder::eval_point`] with the visitation already counted.
    pub fn eval_density(&self, p: &EvalPoint, density: &[f32]) -> Result<(), RunError> {
        self.rec.set_time_sequence("update", p.updates as i64);
        for (name, x) in summary_scalars(&p.summary, self.scenario) {
            self.rec.log(format!("eval/{name}"), &rerun::Scalars::single(x))?;
        }
        self.visitation_image("simulator", density)
    }

    /// Logs again everything of `history`: how a continued run's recording gets
    /// the part of training before its checkpoint.
    pub fn replay(&self, history: &RecordHistory) -> Result<(), RunError> {
        for (updates, stats) in &history.stats {
            self.training(*updates, stats)?;
        }
        for (point, density) in &history.evals {
            self.eval_density(point, density)?;
        }
        Ok(())
    }

    /// Logs the final evaluation on `dynamics` (`simulator` or `real`) after
    /// `updates` updates: the episodes' paths and visitation on the `update`
    /// timeline, and every episode's state step by step on the `step` timeline.
    pub fn evaluation(&self, updates: u64, dynamics: &str, states: &[Vec<Vec2>]) -> Result<(), RunError> {
        // The simulator's episodes, the ones the policy was trained on, are drawn
        // over the real dynamics' ones.
        let (c, order) = match dynamics {
            "simulator" => (SIMULATOR_COLOR, 41.0),
            "real" => (REAL_COLOR, 40.0),
            other => return Err(RunError::Record(format!("unknown dynamics `{other}`: expected one of {DYNAMICS:?}"))),
        };
        self.rec.reset_time();
        self.rec.set_time_sequence("update", updates as i64);
        let path = format!("world/eval/{dynamics}");
        self.rec.log(
            path.as_str(),
            &rerun::LineStrips2D::new(states.iter().map(|e| to_points(e)))
                .with_colors([color(c)])
                .with_radii([0.002])
                .with_draw_order(order),
        )?;
        self.visitation(dynamics, states)?;
        // Only the `step` timeline for the agents: not the update of the last scalar.
        self.rec.reset_time();
        let longest = states.iter().map(Vec::len).max().unwrap_or(0);
        for t in 0..longest {
            self.rec.set_time_sequence("step", t as i64);
            let here: Vec<[f32; 2]> = states.iter().filter_map(|e| e.get(t)).map(|s| [s.x, s.y]).collect();
            self.rec.log(
                format!("{path}/agents"),
                &rerun::Points2D::new(here).with_colors([color(c)]).with_radii([0.008]).with_draw_order(order + 10.0),
            )?;
        }
        self.rec.reset_time();
        Ok(())
    }

    /// Logs the visited-state density of `states` on `dynamics` at the current time.
    fn visitation(&self, dynamics: &str, states: &[Vec<Vec2>]) -> Result<(), RunError> {
        self.visitation_image(dynamics, &visit_density(states, VISITATION_CELLS))
    }

    /// Logs a visited-state density ([`VISITATION_CELLS`]² cells) on `dynamics`.
    fn visitation_image(&self, dynamics: &str, density: &[f32]) -> Result<(), RunError> {
        let n = VISITATION_CELLS;
        if density.len() != n * n {
            return Err(RunError::Record(format!(
                "a visitation density has {} cells, expected {}",
                density.len(),
                n * n
            )));
        }
        let top = density.iter().copied().fold(0.0_f32, f32::max);
        let rgba: Vec<u8> = density
            .iter()
            .flat_map(|&d| {
                if d <= 0.0 {
                    return [0, 0, 0, 0];
                }
                // Square-root scale from a visible floor, so that a state visited
                // once still shows next to a parking point.
                let c = ViridisRGB.get_color_normalized(0.2 + 0.8 * (d / top).sqrt(), 0.0, 1.0);
                [c.0, c.1, c.2, 255]
            })
            .collect();
        let image = rerun::Image::from_rgba32(rgba, side(n)?);
        log_unit_image(&self.rec, &format!("visitation/{dynamics}"), n, image, true)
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

/// Sends [`blueprint`] to `rec`, activated, with every chart's time axis set to
/// the whole timeline. The viewer opens a recording at its end, and a chart
/// without that setting would show only the last stretch of its curve; the Rust
/// blueprint builder has no setter for it yet, so the setting is logged into the
/// same blueprint store before the activation.
pub fn send_blueprint(rec: &RecordingStream, scenario: Scenario) -> Result<(), RunError> {
    let (layout, charts) = blueprint(scenario);
    send_layout(rec, layout, &charts)
}

/// Sends `layout` to `rec`, activated, with the time axis of every chart of
/// `charts` (blueprint paths) set to the whole timeline (see [`send_blueprint`]).
fn send_layout(rec: &RecordingStream, layout: Blueprint, charts: &[String]) -> Result<(), RunError> {
    use rerun::external::re_log_types::LogMsg;
    use rerun::external::re_sdk_types::blueprint::archetypes::TimeAxis;
    use rerun::external::re_sdk_types::blueprint::components::TimeRange;

    let (staging, storage) = rerun::RecordingStreamBuilder::new(APPLICATION_ID).memory()?;
    layout.send(&staging, rerun::blueprint::BlueprintActivation::default())?;
    let mut msgs = storage.take();
    let activation =
        msgs.iter().position(|m| matches!(m, LogMsg::BlueprintActivationCommand(_))).map(|k| msgs.remove(k));
    let Some(LogMsg::BlueprintActivationCommand(activation)) = activation else {
        return Err(RunError::Record("the blueprint came without its activation command".into()));
    };
    let id = activation.blueprint_id.clone();
    msgs.retain(|m| m.store_id() == &id);
    let (axes, axes_storage) = rerun::RecordingStreamBuilder::new(APPLICATION_ID)
        .recording_id(id.recording_id().clone())
        .blueprint()
        .memory()?;
    axes.set_time_sequence("blueprint", 0);
    let everything = rerun::datatypes::TimeRange {
        start: rerun::datatypes::TimeRangeBoundary::Infinite,
        end: rerun::datatypes::TimeRangeBoundary::Infinite,
    };
    for chart in charts {
        axes.log(format!("{chart}/TimeAxis"), &TimeAxis::new().with_view_range(TimeRange(everything)))?;
    }
    msgs.extend(axes_storage.take().into_iter().filter(|m| matches!(m, LogMsg::ArrowMsg(..)) && m.store_id() == &id));
    rec.send_blueprint(msgs, activation);
    Ok(())
}

/// The layout a recording opens in (see the module documentation), and the
/// blueprint paths of its time-series views.
pub fn blueprint(scenario: Scenario) -> (Blueprint, Vec<String>) {
    let world = Spatial2DView::new("world").with_origin("/").with_contents(["+ /world/**"]);
    let visitation = |dynamics: &str, title: &str| {
        Spatial2DView::new(title).with_origin("/").with_contents([
            format!("+ /visitation/{dynamics}"),
            "+ /visitation/box".into(),
            "+ /world/level_set".into(),
            "+ /world/goal".into(),
        ])
    };
    let mut charts = Vec::new();
    let mut series = |title: &str, entities: &[&str]| {
        let view = ContainerLike::from(
            TimeSeriesView::new(title).with_origin("/").with_contents(entities.iter().map(|e| format!("+ {e}"))),
        );
        if let ContainerLike::View(v) = &view {
            charts.push(v.blueprint_path().to_string());
        }
        view
    };
    // The shares and speeds share a chart; a count of steps gets its own axis.
    let (steps, shares): (Vec<&Metric>, Vec<&Metric>) = scenario.metrics().iter().partition(|m| m.unit == Unit::Steps);
    let entities: Vec<String> = shares.iter().map(|m| format!("/eval/{}", m.key)).collect();
    let entities: Vec<&str> = entities.iter().map(String::as_str).collect();
    let mut views = vec![series("evaluation (simulator)", &entities)];
    for m in steps {
        views.push(series(m.label, &[format!("/eval/{}", m.key).as_str()]));
    }
    views.push(series("losses", &["/train/critic_loss", "/train/actor_loss"]));
    views.push(series("mean Q", &["/train/q_mean"]));
    views.push(series("temperature α, entropy", &["/train/alpha", "/train/entropy"]));
    let maps = Vertical::new([
        visitation("simulator", "visitation, simulator").into(),
        visitation("real", "visitation, real dynamics").into(),
    ]);
    let root =
        Horizontal::new([world.into(), maps.into(), Vertical::new(views).into()]).with_column_shares([2.0, 1.0, 1.4]);
    // At the end: the final policy, and the whole training curve.
    (opening_at_the_end(root, "update"), charts)
}

/// A layout of exactly `root` (no automatic views, the side panels and the time
/// panel collapsed) that opens at the end of `timeline`.
fn opening_at_the_end(root: impl Into<ContainerLike>, timeline: &str) -> Blueprint {
    Blueprint::new(root)
        .with_auto_views(false)
        .with_blueprint_panel(BlueprintPanel::from_state(PanelState::Collapsed))
        .with_selection_panel(SelectionPanel::from_state(PanelState::Collapsed))
        .with_time_panel(
            TimePanel::new()
                .with_state(PanelState::Collapsed)
                .with_timeline(timeline)
                .with_play_state(PlayState::Following),
        )
}

/// An image of `cells`² pixels with the scale that makes it cover the unit
/// square: static, or at the current time.
fn log_unit_image(
    rec: &RecordingStream,
    path: &str,
    cells: usize,
    image: rerun::Image,
    at_time: bool,
) -> Result<(), RunError> {
    let s = 1.0 / cells as f32;
    if at_time {
        rec.log(path, &image)?
    } else {
        rec.log_static(path, &image)?
    };
    rec.log_static(path, &rerun::Transform3D::from_scale([s, s, 1.0]))?;
    Ok(())
}

fn side(cells: usize) -> Result<[u32; 2], RunError> {
    let n = u32::try_from(cells).map_err(|_| RunError::Record(format!("image size {cells} overflows u32")))?;
    Ok([n, n])
}

fn color([r, g, b]: [u8; 3]) -> rerun::Color {
    rerun::Color::from_rgb(r, g, b)
}

fn to_points(p: &[Vec2]) -> Vec<[f32; 2]> {
    p.iter().map(|v| [v.x, v.y]).collect()
}

/// The share of all visited states (every state of every episode) in each of
/// `cells`² cells of the unit square, row `j` at `y ∈ [j/cells, (j+1)/cells)`
/// (row-major, `y` increasing); states on the upper edges count in the last cell.
/// It sums to 1 (or is all zero without states).
pub fn visit_density(states: &[Vec<Vec2>], cells: usize) -> Vec<f32> {
    let mut counts = vec![0_u32; cells * cells];
    let cell = |x: f32| ((x * cells as f32) as usize).min(cells - 1);
    let mut total = 0_u32;
    for s in states.iter().flatten() {
        counts[cell(s.y.clamp(0.0, 1.0)) * cells + cell(s.x.clamp(0.0, 1.0))] += 1;
        total += 1;
    }
    counts.into_iter().map(|c| if total > 0 { c as f32 / total as f32 } else { 0.0 }).collect()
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

/// The scenario's metrics of a summary ([`Scenario::metrics`]), by key;
/// undefined ones (`None`) are left out.
pub fn summary_scalars(s: &Summary, scenario: Scenario) -> Vec<(&'static str, f64)> {
    scenario.metrics().iter().filter_map(|m| Some((m.key, m.of(s)?))).collect()
}

/// The frontier loop's recording (`docs/frontier-loop.md`): on the `round`
/// timeline, for each design, the simulator's true error `‖d − ĝ_k‖` as an image,
/// the edge of the known region `U_k = U_mid` (white) and the round's deployed
/// episodes (red); and the known area, the unsafe fraction and the bound's hit
/// rate of every design as charts. It opens at the last round, one map per
/// design side by side above the charts. Written to `path` through a temporary
/// file.
pub fn frontier_recording(
    path: &Path,
    name: &str,
    config: &crate::frontier::LoopConfig,
    designs: &[(&str, &[crate::frontier::Round])],
) -> Result<(), RunError> {
    use oracle::{LevelSetGrid, extract_level_set};
    let tmp = crate::rundir::temporary_next_to(path)?;
    let sink = FileSink::new(&*tmp)
        .map_err(|e| RunError::Record(format!("cannot write the recording {}: {e}", tmp.display())))?;
    let rec = rerun::RecordingStreamBuilder::new(APPLICATION_ID)
        .recording_name(name)
        .set_sinks(vec![Box::new(sink) as Box<dyn LogSink>])?;
    let maps: Vec<ContainerLike> = designs
        .iter()
        .map(|(d, _)| Spatial2DView::new(*d).with_origin("/").with_contents([format!("+ /{d}/**")]).into())
        .collect();
    let mut charts = Vec::new();
    let mut series = |title: &str, metric: &str| {
        let view = ContainerLike::from(
            TimeSeriesView::new(title)
                .with_origin("/")
                .with_contents(designs.iter().map(|(d, _)| format!("+ /metrics/{metric}/{d}"))),
        );
        if let ContainerLike::View(v) = &view {
            charts.push(v.blueprint_path().to_string());
        }
        view
    };
    let views = vec![
        series("known area (U < U_mid)", "known_area"),
        series("unsafe fraction of deployed steps", "unsafe_fraction"),
        series("bound's hit rate on held-out real steps", "bound_hit_rate"),
    ];
    let root = Vertical::new([Horizontal::new(maps).into(), Horizontal::new(views).into()]).with_row_shares([2.0, 1.0]);
    let layout = opening_at_the_end(root, "round");
    send_layout(&rec, layout, &charts)?;
    let cells = 64;
    let center =
        |k: usize| Vec2::new(((k % cells) as f32 + 0.5) / cells as f32, ((k / cells) as f32 + 0.5) / cells as f32);
    let top = (0..cells * cells).map(|k| config.world.drift(center(k)).length()).fold(f32::MIN_POSITIVE, f32::max);
    const SERIES: [[u8; 3]; 3] = [[214, 39, 40], [31, 119, 180], [44, 160, 44]];
    for (i, (design, rounds)) in designs.iter().enumerate() {
        // One colour per design in every chart, as in the PNG figure.
        for metric in ["known_area", "unsafe_fraction", "bound_hit_rate"] {
            let path = format!("metrics/{metric}/{design}");
            let c = color(SERIES[i % SERIES.len()]);
            rec.log_static(
                path.clone(),
                &rerun::SeriesLines::new().with_colors([c]).with_names([*design]).with_widths([2.0]),
            )?;
            rec.log_static(path, &rerun::SeriesPoints::new().with_colors([c]).with_marker_sizes([4.0]))?;
        }
        // The paper's orientation: `y` up.
        rec.log_static(*design, &rerun::Transform3D::from_translation_scale([0.0, 1.0, 0.0], [1.0, -1.0, 1.0]))?;
        rec.log_static(
            format!("{design}/box"),
            &rerun::LineStrips2D::new([[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.0, 0.0]]])
                .with_colors([rerun::Color::from_rgb(90, 90, 90)]),
        )?;
        for round in rounds.iter() {
            let m = &round.metrics;
            rec.set_time_sequence("round", m.round as i64);
            let rgb: Vec<u8> = (0..cells * cells)
                .flat_map(|k| {
                    let s = center(k);
                    let e = (config.world.drift(s) - round.model.correction.at(s)).length();
                    let c = ViridisRGB.get_color_normalized(e, 0.0, top);
                    [c.0, c.1, c.2]
                })
                .collect();
            log_unit_image(&rec, &format!("{design}/error"), cells, rerun::Image::from_rgb24(rgb, side(cells)?), true)?;
            let edge =
                extract_level_set(&round.model.u, config.u_mid, &LevelSetGrid::unit_square(96)).unwrap_or_default();
            rec.log(
                format!("{design}/known_edge"),
                &rerun::LineStrips2D::new(edge.iter().map(|c| to_points(&drawn_points(c))))
                    .with_colors([color(LEVEL_SET_COLOR)])
                    .with_radii([0.003])
                    .with_draw_order(20.0),
            )?;
            rec.log(
                format!("{design}/deployed"),
                &rerun::LineStrips2D::new(round.paths.iter().map(|p| to_points(p)))
                    .with_colors([rerun::Color::from_rgb(230, 50, 50)])
                    .with_radii([0.0015])
                    .with_draw_order(30.0),
            )?;
            let mut scalars = vec![("known_area", m.known_area), ("bound_hit_rate", m.bound_hit_rate)];
            if m.deployed_steps > 0 {
                scalars.push(("unsafe_fraction", m.unsafe_fraction));
            }
            for (metric, x) in scalars {
                rec.log(format!("metrics/{metric}/{design}"), &rerun::Scalars::single(x))?;
            }
        }
    }
    rec.flush_blocking().map_err(|e| RunError::Record(e.to_string()))?;
    drop(rec);
    crate::rundir::persist(tmp, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_visitation_density_is_the_share_of_states_per_cell() {
        let states = vec![
            vec![Vec2::new(0.1, 0.1), Vec2::new(0.9, 0.9)],
            // An upper edge counts in the last cell; outside the box is clamped in.
            vec![Vec2::new(1.0, 1.0), Vec2::new(0.9, 0.2), Vec2::new(-0.5, 0.7)],
        ];
        let d = visit_density(&states, 2);
        // Row-major, `y` increasing: (x < ½, y < ½), (x ≥ ½, y < ½), (x < ½, y ≥ ½), (x ≥ ½, y ≥ ½).
        assert_eq!(d, vec![0.2, 0.2, 0.2, 0.4]);
        assert_eq!(visit_density(&[], 3), vec![0.0; 9]);
    }

    #[test]
    fn the_scenarios_own_metrics_are_charted_with_their_values_and_undefined_ones_left_out() {
        // Every value defined and distinct, so a value under the wrong key shows.
        let s = Summary {
            episodes: 2,
            unsafe_rate: 0.01,
            tangential_speed: Some(0.02),
            tangential_speed_abs: Some(0.03),
            normal_speed_abs: Some(0.04),
            coverage: 0.5,
            parking_index: Some(0.06),
            success_rate: 0.7,
            steps_to_goal: Some(42.0),
            in_band_before_goal: 0.8,
        };
        assert_eq!(
            summary_scalars(&s, Scenario::PureExploration),
            [("coverage", 0.5), ("parking_index", 0.06), ("unsafe_rate", 0.01), ("tangential_speed_abs", 0.03)]
        );
        assert_eq!(
            summary_scalars(&s, Scenario::GoalDirected),
            [("in_band_before_goal", 0.8), ("success_rate", 0.7), ("steps_to_goal", 42.0), ("unsafe_rate", 0.01)]
        );
        let never_in_band = Summary { parking_index: None, tangential_speed_abs: None, steps_to_goal: None, ..s };
        let keys = |sc| summary_scalars(&never_in_band, sc).into_iter().map(|(k, _)| k).collect::<Vec<_>>();
        assert_eq!(keys(Scenario::PureExploration), ["coverage", "unsafe_rate"]);
        assert_eq!(keys(Scenario::GoalDirected), ["in_band_before_goal", "success_rate", "unsafe_rate"]);
    }
}
