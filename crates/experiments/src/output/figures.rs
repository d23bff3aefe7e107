//! PNG figures in the layout of the paper's panels, drawn with plotters and an
//! embedded DejaVu font (nothing depends on the system's fonts):
//!
//! - a **visitation map**: the evaluation trajectories over the `U` heat map, with
//!   the level set (white), the band's edges (grey), the shaping field (orange
//!   arrows, vector-field designs) and the goal disc (green, goal-directed);
//! - **training curves**: the scenario's own metrics ([`metrics::Scenario::metrics`]:
//!   coverage, parking, unsafe rate and speed on the manifold for pure exploration;
//!   the in-band fraction before the goal, success, steps to the goal and unsafe
//!   rate goal-directed) of the frozen policy over training;
//! - a **comparison** of both reward designs: their maps side by side above their
//!   curves on shared axes.

use std::path::Path;
use std::sync::Once;

use glam::Vec2;
use metrics::Metric;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::colors::colormaps::{ColorMap, ViridisRGB};

use crate::output::scene::{Scene, drawn_points};
use crate::train::{EvalPoint, RunError};

/// One design's data for a figure.
pub struct Panel<'a> {
    /// Title of its map and label of its curves.
    pub label: &'a str,
    /// The static picture (heat map, level set, field).
    pub scene: &'a Scene,
    /// Evaluation episodes, each its visited states.
    pub states: &'a [Vec<Vec2>],
    /// The training curve.
    pub curve: &'a [EvalPoint],
}

/// Side of one map panel in pixels.
const MAP: u32 = 600;
/// Size of one curve panel in pixels.
const CURVE: (u32, u32) = (400, 340);
/// Heat-map cells drawn per axis (the scene's grid is sub-sampled to this).
const HEAT_CELLS: usize = 128;
/// Colours of the designs in curves, in panel order (the first four of the
/// `tab10` palette, then the rest of it).
pub(crate) const SERIES: [RGBColor; 10] = [
    RGBColor(214, 39, 40),
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

fn register_font() {
    static FONT: Once = Once::new();
    FONT.call_once(|| {
        // The bytes are DejaVu Sans, a valid TrueType font: registration cannot fail.
        plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular())
            .unwrap_or_else(|_| unreachable!("DejaVu Sans is a valid font"));
    });
}

/// Draws into a temporary PNG next to `path` and moves it into place
/// ([`crate::output::rundir::write_with`]), so that an interrupted run never leaves a
/// half-drawn figure.
pub(crate) fn atomic_png(path: &Path, draw: impl FnOnce(&Path) -> Result<(), RunError>) -> Result<(), RunError> {
    register_font();
    crate::output::rundir::write_with(path, draw).map_err(|e| match e {
        // The drawing backend's errors do not say which file.
        RunError::Figure(problem) => RunError::Figure(format!("{}: {problem}", path.display())),
        other => other,
    })
}

pub(crate) fn err(e: impl std::fmt::Display) -> RunError {
    RunError::Figure(e.to_string())
}

/// Draws `scene` and `states` into `area`.
fn draw_map(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    title: &str,
    scene: &Scene,
    states: &[Vec<Vec2>],
) -> Result<(), RunError> {
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 20))
        .margin(8)
        .x_label_area_size(28)
        .y_label_area_size(36)
        .build_cartesian_2d(0f32..1f32, 0f32..1f32)
        .map_err(err)?;
    chart.configure_mesh().disable_mesh().x_labels(6).y_labels(6).draw().map_err(err)?;
    let n = scene.resolution;
    let cells = HEAT_CELLS.min(n);
    let top = scene.heat_max.max(f32::MIN_POSITIVE);
    let size = 1.0 / cells as f32;
    chart
        .draw_series((0..cells * cells).map(|k| {
            let (i, j) = (k % cells, k / cells);
            // The scene's cell nearest to this cell's centre.
            let (si, sj) =
                (((i as f32 + 0.5) * size * n as f32) as usize, ((j as f32 + 0.5) * size * n as f32) as usize);
            let u = scene.heat[sj.min(n - 1) * n + si.min(n - 1)];
            let (x, y) = (i as f32 * size, j as f32 * size);
            Rectangle::new([(x, y), (x + size, y + size)], ViridisRGB.get_color_normalized(u, 0.0, top).filled())
        }))
        .map_err(err)?;
    for edge in &scene.band_edges {
        chart
            .draw_series(LineSeries::new(
                drawn_points(edge).into_iter().map(|v| (v.x, v.y)),
                RGBColor(200, 200, 200).stroke_width(1),
            ))
            .map_err(err)?;
    }
    for c in &scene.level_set {
        chart
            .draw_series(LineSeries::new(drawn_points(c).into_iter().map(|v| (v.x, v.y)), WHITE.stroke_width(2)))
            .map_err(err)?;
    }
    let arrow = RGBColor(255, 160, 60).mix(0.8).stroke_width(1);
    for &(s, f) in &scene.arrows {
        let tip = s + f;
        let back = -f.normalize_or_zero() * f.length().min(0.012) * 0.8;
        let (l, r) = (tip + Vec2::from_angle(0.5).rotate(back), tip + Vec2::from_angle(-0.5).rotate(back));
        chart.draw_series(std::iter::once(PathElement::new(vec![(s.x, s.y), (tip.x, tip.y)], arrow))).map_err(err)?;
        chart
            .draw_series(std::iter::once(PathElement::new(vec![(l.x, l.y), (tip.x, tip.y), (r.x, r.y)], arrow)))
            .map_err(err)?;
    }
    if let Some(goal) = scene.goal_outline(64) {
        chart
            .draw_series(LineSeries::new(goal.into_iter().map(|v| (v.x, v.y)), RGBColor(60, 220, 60).stroke_width(2)))
            .map_err(err)?;
    }
    for (k, episode) in states.iter().enumerate() {
        let hue = k as f64 / states.len().max(1) as f64;
        let color = HSLColor(hue, 0.9, 0.6);
        chart
            .draw_series(LineSeries::new(episode.iter().map(|v| (v.x, v.y)), color.mix(0.7).stroke_width(1)))
            .map_err(err)?;
        chart.draw_series(episode.iter().map(|v| Circle::new((v.x, v.y), 2, color.filled()))).map_err(err)?;
        if let Some(s0) = episode.first() {
            chart.draw_series(std::iter::once(Cross::new((s0.x, s0.y), 4, WHITE.stroke_width(1)))).map_err(err)?;
        }
    }
    Ok(())
}

/// The metrics the panels' scenario is judged by, one curve panel each.
fn metrics_of(panels: &[Panel<'_>]) -> &'static [Metric] {
    panels.first().map_or(&[], |p| p.scene.scenario.metrics())
}

fn draw_curve(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    metric: &Metric,
    panels: &[Panel<'_>],
) -> Result<(), RunError> {
    let x_max = panels.iter().flat_map(|p| p.curve.iter().map(|e| e.updates)).max().unwrap_or(1).max(1) as f64;
    let y_max =
        panels.iter().flat_map(|p| p.curve.iter().filter_map(|e| metric.of(&e.summary))).fold(0.0_f64, f64::max);
    // Headroom above the highest point for the legend, one line per panel, so
    // that it never covers a curve.
    let y_top = if y_max > 0.0 { y_max * (1.15 + 0.12 * panels.len() as f64) } else { 1.0 };
    let mut chart = ChartBuilder::on(area)
        .caption(metric.title, ("sans-serif", 18))
        .margin(8)
        .x_label_area_size(32)
        .y_label_area_size(52)
        .build_cartesian_2d(0f64..x_max, 0f64..y_top)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("gradient updates")
        .x_labels(5)
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_labels(6)
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(err)?;
    for (k, p) in panels.iter().enumerate() {
        let color = SERIES[k % SERIES.len()];
        let points: Vec<(f64, f64)> =
            p.curve.iter().filter_map(|e| metric.of(&e.summary).map(|y| (e.updates as f64, y))).collect();
        chart
            .draw_series(LineSeries::new(points.iter().copied(), color.stroke_width(2)))
            .map_err(err)?
            .label(p.label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2)));
        chart.draw_series(points.iter().map(|&(x, y)| Circle::new((x, y), 3, color.filled()))).map_err(err)?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(err)?;
    Ok(())
}

/// The visitation map of one design: one panel per `(title, states)`, side by side
/// (for example the simulator and the "real" dynamics).
pub fn visitation(path: &Path, scene: &Scene, maps: &[(&str, &[Vec<Vec2>])]) -> Result<(), RunError> {
    atomic_png(path, |path| {
        let root = BitMapBackend::new(path, (MAP * maps.len().max(1) as u32, MAP)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        for (area, (title, states)) in root.split_evenly((1, maps.len().max(1))).iter().zip(maps) {
            draw_map(area, title, scene, states)?;
        }
        root.present().map_err(err)
    })
}

/// Maps of several runs, each over its own scene, `columns` to a row.
pub fn map_grid(path: &Path, maps: &[(&str, &Scene, &[Vec<Vec2>])], columns: usize) -> Result<(), RunError> {
    const SIDE: u32 = 420;
    let columns = columns.clamp(1, maps.len().max(1));
    let rows = maps.len().div_ceil(columns).max(1);
    atomic_png(path, |path| {
        let root = BitMapBackend::new(path, (SIDE * columns as u32, SIDE * rows as u32)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        for (area, (title, scene, states)) in root.split_evenly((rows, columns)).iter().zip(maps) {
            draw_map(area, title, scene, states)?;
        }
        root.present().map_err(err)
    })
}

/// The training curves of one or more designs of one scenario, on shared axes.
pub fn training_curves(path: &Path, panels: &[Panel<'_>]) -> Result<(), RunError> {
    atomic_png(path, |path| {
        let metrics = metrics_of(panels);
        let root = BitMapBackend::new(path, (CURVE.0 * metrics.len() as u32, CURVE.1)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        for (area, metric) in root.split_evenly((1, metrics.len())).iter().zip(metrics) {
            draw_curve(area, metric, panels)?;
        }
        root.present().map_err(err)
    })
}

/// The designs of a scenario: their visitation maps side by side, their training
/// curves below.
pub fn comparison(path: &Path, title: &str, panels: &[Panel<'_>]) -> Result<(), RunError> {
    atomic_png(path, |path| {
        let metrics = metrics_of(panels);
        let cols = panels.len().max(1) as u32;
        let width = (MAP * cols).max(CURVE.0 * metrics.len() as u32);
        // The maps stay square (the box is a square): as wide as the row of curves
        // makes each column, and as tall.
        let side = width / cols;
        let root = BitMapBackend::new(path, (width, 40 + side + CURVE.1)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let root = root.titled(title, ("sans-serif", 24)).map_err(err)?;
        let (maps, curves) = root.split_vertically(side);
        for (area, p) in maps.split_evenly((1, panels.len().max(1))).iter().zip(panels) {
            draw_map(area, p.label, p.scene, p.states)?;
        }
        for (area, metric) in curves.split_evenly((1, metrics.len())).iter().zip(metrics) {
            draw_curve(area, metric, panels)?;
        }
        root.present().map_err(err)
    })
}

/// One quantity of a round (none where the round does not have it).
type RoundValue = fn(&crate::frontier::RoundMetrics) -> Option<f64>;

/// Side of one round's panel in [`frontier_rounds`], in pixels.
const ROUND: u32 = 300;

/// The frontier loop round by round: one row per design, one panel per round,
/// each the simulator's true error `‖d(s) − ĝ_k(s)‖` (viridis, the same scale in
/// every panel), the edge of the known region `U_k = U_mid` (white) and the
/// round's deployed episodes (red); below, the known area and the unsafe fraction
/// of every design over the rounds.
pub fn frontier_rounds(
    path: &Path,
    title: &str,
    config: &crate::frontier::LoopConfig,
    designs: &[(&str, &[crate::frontier::Round])],
) -> Result<(), RunError> {
    use oracle::{LevelSetGrid, Oracle, extract_level_set};
    atomic_png(path, |path| {
        let cols = designs.iter().map(|(_, r)| r.len()).max().unwrap_or(1).max(2) as u32;
        let rows = designs.len().max(1) as u32;
        let root = BitMapBackend::new(path, (ROUND * cols, 40 + ROUND * rows + CURVE.1)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let root = root.titled(title, ("sans-serif", 24)).map_err(err)?;
        let (maps, curves) = root.split_vertically(ROUND * rows);
        let cells = 64;
        let world = |s: Vec2| config.world.drift(s);
        let top = (0..cells * cells)
            .map(|k| {
                world(Vec2::new(((k % cells) as f32 + 0.5) / cells as f32, ((k / cells) as f32 + 0.5) / cells as f32))
                    .length()
            })
            .fold(f32::MIN_POSITIVE, f32::max);
        let areas = maps.split_evenly((rows as usize, cols as usize));
        for (row, (design, rounds)) in designs.iter().enumerate() {
            for (col, round) in rounds.iter().enumerate() {
                let area = &areas[row * cols as usize + col];
                let m = &round.metrics;
                let caption = format!("{design}, round {}: known {:.2}", m.round, m.known_area);
                let mut chart = ChartBuilder::on(area)
                    .caption(caption, ("sans-serif", 14))
                    .margin(4)
                    .x_label_area_size(18)
                    .y_label_area_size(24)
                    .build_cartesian_2d(0f32..1f32, 0f32..1f32)
                    .map_err(err)?;
                chart.configure_mesh().disable_mesh().x_labels(3).y_labels(3).draw().map_err(err)?;
                let size = 1.0 / cells as f32;
                chart
                    .draw_series((0..cells * cells).map(|k| {
                        let (x, y) = ((k % cells) as f32 * size, (k / cells) as f32 * size);
                        let s = Vec2::new(x + 0.5 * size, y + 0.5 * size);
                        let e = (world(s) - round.model.correction.at(s)).length();
                        Rectangle::new(
                            [(x, y), (x + size, y + size)],
                            ViridisRGB.get_color_normalized(e, 0.0, top).filled(),
                        )
                    }))
                    .map_err(err)?;
                for path in &round.paths {
                    chart
                        .draw_series(LineSeries::new(
                            path.iter().map(|v| (v.x, v.y)),
                            RGBColor(230, 50, 50).mix(0.6).stroke_width(1),
                        ))
                        .map_err(err)?;
                }
                if let Ok(edge) = extract_level_set(&round.model.u, config.u_mid, &LevelSetGrid::unit_square(96)) {
                    for c in &edge {
                        chart
                            .draw_series(LineSeries::new(
                                drawn_points(c).into_iter().map(|v| (v.x, v.y)),
                                WHITE.stroke_width(2),
                            ))
                            .map_err(err)?;
                    }
                }
                debug_assert!(round.model.u.dim() == 2);
            }
        }
        let halves = curves.split_evenly((1, 2));
        let series: [(&str, RoundValue); 2] = [
            ("known area (U < U_mid)", |m| Some(m.known_area)),
            ("unsafe fraction of deployed steps", |m| (m.deployed_steps > 0).then_some(m.unsafe_fraction)),
        ];
        for (area, (label, value)) in halves.iter().zip(series) {
            let points: Vec<Vec<(f32, f32)>> = designs
                .iter()
                .map(|(_, rounds)| {
                    rounds
                        .iter()
                        .filter_map(|r| value(&r.metrics).map(|v| (r.metrics.round as f32, v as f32)))
                        .collect()
                })
                .collect();
            let top = points.iter().flatten().map(|p| p.1).fold(0.05_f32, f32::max) * 1.1;
            let last = points.iter().flatten().map(|p| p.0).fold(1.0_f32, f32::max);
            let mut chart = ChartBuilder::on(area)
                .caption(label, ("sans-serif", 16))
                .margin(10)
                .x_label_area_size(30)
                .y_label_area_size(44)
                .build_cartesian_2d(0f32..last, 0f32..top)
                .map_err(err)?;
            chart.configure_mesh().x_desc("round").x_labels(last as usize + 1).draw().map_err(err)?;
            for (i, ((design, _), pts)) in designs.iter().zip(&points).enumerate() {
                let color = SERIES[i % SERIES.len()];
                chart
                    .draw_series(LineSeries::new(pts.iter().copied(), color.stroke_width(2)))
                    .map_err(err)?
                    .label(*design)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color.stroke_width(2)));
                chart.draw_series(pts.iter().map(|&p| Circle::new(p, 3, color.filled()))).map_err(err)?;
            }
            chart
                .configure_series_labels()
                .border_style(BLACK)
                .background_style(WHITE.mix(0.8))
                .position(SeriesLabelPosition::UpperLeft)
                .draw()
                .map_err(err)?;
        }
        root.present().map_err(err)
    })
}
