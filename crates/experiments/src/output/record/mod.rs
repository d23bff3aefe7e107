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
//! A recording always goes to a file: it is kept in memory while the run logs
//! into it and written by [`Recorder::finish`], under a temporary name next to the
//! file and moved into place once complete (an interrupted run leaves no file that
//! looks complete, and a full disk is an error naming the file, where a background
//! writer thread could only log it); it can stream to a viewer at the same time.
//! A viewer that goes away mid-run costs only its own stream: training goes on
//! and the file keeps everything. All logging happens on the caller's
//! thread (`set_time` is per thread).
//!
//! The layout is built in `blueprint`, the viewer is started or probed in
//! `viewer`; the frontier loop's recording, which shares the helpers here, lives
//! with the loop ([`crate::frontier::record`]).

use std::path::{Path, PathBuf};

use glam::Vec2;
use plotters::style::colors::colormaps::{ColorMap, ViridisRGB};
use rerun::RecordingStream;
use rerun::sink::{GrpcSink, LogSink, MemorySink, MemorySinkStorage};
use sac_flow::UpdateStats;
use serde::{Deserialize, Serialize};

use crate::error::RunError;
use crate::metrics::{Scenario, Summary};
use crate::output::rundir;
use crate::output::scene::{Scene, drawn_points};
use crate::train::EvalPoint;

mod blueprint;
mod viewer;

pub use blueprint::{blueprint, send_blueprint};
pub(crate) use blueprint::{opening_at_the_end, send_layout};
pub use viewer::{DEFAULT_VIEWER_URL, Viewer, check_viewer, spawn_viewer};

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
    /// The file the recording is for, if any.
    file: Option<RecordingFile>,
    /// Whether a viewer receives the stream too.
    streaming: bool,
    /// The scenario: which metrics it charts.
    scenario: Scenario,
}

impl Recorder {
    /// A recording named `name` of a run whose static picture is `scene`, saved to
    /// `path` by [`Recorder::finish`] and streamed to `viewer`. It starts with the
    /// blueprint and the scene. With [`Viewer::Spawn`], call [`spawn_viewer`] first.
    pub fn create(name: &str, path: &Path, viewer: &Viewer, scene: &Scene) -> Result<Self, RunError> {
        let rec = rerun::RecordingStreamBuilder::new(APPLICATION_ID).recording_name(name).buffered()?;
        let (file, sink) = RecordingFile::new(&rec, path);
        let mut sinks = vec![sink];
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
        rec.set_sinks(sinks);
        let recorder = Self { rec, file: Some(file), streaming, scenario: scene.scenario };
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

    /// Flushes the recording and, for a file, writes it (atomically; an error names
    /// the file and its cause). A failed flush with a viewer attached may be the
    /// viewer's having gone away: the file is written all the same, and the warning
    /// returned for the caller to show.
    pub fn finish(self) -> Result<Option<String>, RunError> {
        let mut warning = None;
        if let Err(e) = self.rec.flush_blocking()
            && self.streaming
        {
            warning = Some(format!("the Rerun viewer may have missed part of the recording ({e})"));
        }
        let Self { rec, file, .. } = self;
        if let Some(file) = file {
            file.write(rec)?;
        }
        Ok(warning)
    }
}

/// A recording meant for a file, kept in memory until [`RecordingFile::write`].
pub(crate) struct RecordingFile {
    storage: MemorySinkStorage,
    path: PathBuf,
}

impl RecordingFile {
    /// The file `path` of `rec`, and the sink that `rec` must log into for it.
    fn new(rec: &RecordingStream, path: &Path) -> (Self, Box<dyn LogSink>) {
        let sink = MemorySink::new(rec.clone());
        (Self { storage: sink.buffer(), path: path.to_path_buf() }, Box::new(sink))
    }

    /// Encodes everything `rec` logged and writes it to the file, atomically
    /// (through a temporary file next to it): an error names the file and the
    /// operating system's cause, and leaves no file behind.
    pub(crate) fn write(self, rec: RecordingStream) -> Result<(), RunError> {
        let Self { storage, path } = self;
        let bytes = storage
            .drain_as_bytes()
            .map_err(|e| RunError::Record(format!("{}: the recording could not be encoded: {e}", path.display())))?;
        drop(rec);
        drop(storage);
        Ok(rundir::write_atomic(&path, bytes)?)
    }
}

/// A recording named `name` for the file `path` only, written by
/// [`RecordingFile::write`]: the whole-run recordings made at the end.
pub(crate) fn file_recording(path: &Path, name: &str) -> Result<(RecordingFile, RecordingStream), RunError> {
    let rec = rerun::RecordingStreamBuilder::new(APPLICATION_ID).recording_name(name).buffered()?;
    let (file, sink) = RecordingFile::new(&rec, path);
    rec.set_sinks(vec![sink]);
    Ok((file, rec))
}

/// Logs `image` (`cells`² pixels) at `path` with the scale that makes it cover
/// the unit square: static, or at the current time.
pub(crate) fn log_unit_image(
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

pub(crate) fn side(cells: usize) -> Result<[u32; 2], RunError> {
    let n = u32::try_from(cells).map_err(|_| RunError::Record(format!("image size {cells} overflows u32")))?;
    Ok([n, n])
}

pub(crate) fn color([r, g, b]: [u8; 3]) -> rerun::Color {
    rerun::Color::from_rgb(r, g, b)
}

pub(crate) fn to_points(p: &[Vec2]) -> Vec<[f32; 2]> {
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

/// The scenario's metrics of a summary ([`Scenario::metrics`]), by key;
/// undefined ones (`None`) are left out.
pub fn summary_scalars(s: &Summary, scenario: Scenario) -> Vec<(&'static str, f64)> {
    scenario.metrics().iter().filter_map(|m| Some((m.key, m.of(s)?))).collect()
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
