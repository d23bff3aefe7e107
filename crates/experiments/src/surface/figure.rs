//! The surface scenario's figure: one column per design (and plane schedule), with
//! the deployed trajectories in three orthographic projections over the level
//! sphere's outline, and below them the sphere's coverage on an equal-area map.
//!
//! The map's coordinates are equal-area, so each cell holds the same share of the
//! sphere and the picture does not exaggerate any region: in 3-D the cylindrical
//! projection of Lambert (longitude `atan2(x₁, x₀)` across, `x₂/R` up); in 4-D the
//! Hopf coordinates `θ₁ = atan2(x₁, x₀)` across and `sin²ψ = (x₂² + x₃²)/R²` up, the
//! third coordinate `θ₂` summed over. Each cell is coloured by the share of its
//! points that were covered (black none, yellow all).

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::colors::colormaps::{ColorMap, ViridisRGB};

use super::Deployment;
use crate::metrics::surface::SurfaceSummary;
use crate::output::figures::{atomic_png, err};
use crate::train::RunError;

/// One column of the figure.
pub struct SurfacePanel<'a> {
    /// The column's title (design, and plane schedule where there is one).
    pub label: String,
    /// What was deployed.
    pub deployment: &'a Deployment,
    /// The sphere's `M × d` points and whether each was covered.
    pub points: &'a [f32],
    /// Whether each point was covered.
    pub covered: &'a [bool],
    /// The deployment's metrics, in the column's caption.
    pub summary: &'a SurfaceSummary,
}

/// Side of one projection panel in pixels.
const SIDE: u32 = 320;
/// Height of the coverage map.
const MAP_HEIGHT: u32 = 220;
/// Cells of the coverage map (across, up).
const CELLS: (usize, usize) = (36, 16);

/// The axes of the three projections.
fn projections(d: usize) -> [(usize, usize); 3] {
    if d == 3 { [(0, 1), (0, 2), (1, 2)] } else { [(0, 1), (0, 2), (2, 3)] }
}

/// A point's equal-area map coordinates (see the module's doc), both in `[0, 1]`.
fn map_coordinates(p: &[f32], center: &[f32], radius: f32) -> (f32, f32) {
    let x: Vec<f32> = p.iter().zip(center).map(|(a, c)| (a - c) / radius).collect();
    let across = (x[1].atan2(x[0]) + std::f32::consts::PI) / std::f32::consts::TAU;
    let up = if x.len() == 3 { (x[2] + 1.0) / 2.0 } else { x[2] * x[2] + x[3] * x[3] };
    (across.clamp(0.0, 1.0), up.clamp(0.0, 1.0))
}

/// Draws the figure of `panels` (one per column) into `path`, with `title` above.
pub fn draw(
    path: &Path,
    title: &str,
    center: &[f32],
    radius: f32,
    panels: &[SurfacePanel<'_>],
) -> Result<(), RunError> {
    let d = center.len();
    let width = SIDE * panels.len().max(1) as u32;
    let height = 40 + 44 + 3 * SIDE + MAP_HEIGHT;
    atomic_png(path, |tmp| {
        let root = BitMapBackend::new(tmp, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let (head, body) = root.split_vertically(40);
        // A title that fits a single column too: smaller, and on two lines there.
        let size = if panels.len() > 2 { 22 } else { 14 };
        let lines = wrap(title, (width as f32 / (0.55 * size as f32)) as usize);
        for (line, area) in lines.iter().zip(head.split_evenly((lines.len(), 1))) {
            area.titled(line, ("sans-serif", size)).map_err(err)?;
        }
        let columns = body.split_evenly((1, panels.len().max(1)));
        for (panel, area) in panels.iter().zip(&columns) {
            draw_column(area, panel, center, radius, d)?;
        }
        root.present().map_err(err)
    })
}

/// `text` in lines of at most `width` characters, broken at spaces (a longer word
/// gets a line of its own).
fn wrap(text: &str, width: usize) -> Vec<String> {
    let mut lines: Vec<String> = Vec::new();
    for word in text.split(' ') {
        match lines.last_mut() {
            Some(line) if line.chars().count() + 1 + word.chars().count() <= width => {
                line.push(' ');
                line.push_str(word);
            }
            _ => lines.push(word.to_string()),
        }
    }
    lines
}

fn draw_column(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    panel: &SurfacePanel<'_>,
    center: &[f32],
    radius: f32,
    d: usize,
) -> Result<(), RunError> {
    let (top, rest) = area.split_vertically(44);
    let s = panel.summary;
    let (name, numbers) = top.split_vertically(22);
    name.titled(&panel.label, ("sans-serif", 16)).map_err(err)?;
    numbers
        .titled(
            &format!("coverage {:.2} · unsafe {:.3} · {} planes", s.coverage, s.unsafe_rate, s.distinct_planes),
            ("sans-serif", 13),
        )
        .map_err(err)?;
    let (projections_area, map_area) = rest.split_vertically(3 * SIDE);
    let rows = projections_area.split_evenly((3, 1));
    let episodes = &panel.deployment.episodes;
    for ((i, j), cell) in projections(d).into_iter().zip(&rows) {
        let mut chart = ChartBuilder::on(cell)
            .margin(6)
            .x_label_area_size(34)
            .y_label_area_size(40)
            .build_cartesian_2d(0f32..1f32, 0f32..1f32)
            .map_err(err)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(3)
            .y_labels(3)
            .x_desc(format!("s{i}"))
            .y_desc(format!("s{j}"))
            .draw()
            .map_err(err)?;
        let outline: Vec<(f32, f32)> = (0..=96)
            .map(|k| {
                let a = k as f32 / 96.0 * std::f32::consts::TAU;
                (center[i] + radius * a.cos(), center[j] + radius * a.sin())
            })
            .collect();
        chart.draw_series(LineSeries::new(outline, BLACK.stroke_width(1))).map_err(err)?;
        for (k, e) in episodes.iter().enumerate() {
            let color = HSLColor(k as f64 / episodes.len().max(1) as f64, 0.85, 0.45);
            chart
                .draw_series(LineSeries::new(e.chunks(d).map(|p| (p[i], p[j])), color.mix(0.6).stroke_width(1)))
                .map_err(err)?;
        }
    }
    // The coverage map: the share of covered points per equal-area cell.
    let (mut hits, mut all) = (vec![0u32; CELLS.0 * CELLS.1], vec![0u32; CELLS.0 * CELLS.1]);
    for (p, &c) in panel.points.chunks(d).zip(panel.covered) {
        let (a, b) = map_coordinates(p, center, radius);
        let cell = ((b * CELLS.1 as f32) as usize).min(CELLS.1 - 1) * CELLS.0
            + ((a * CELLS.0 as f32) as usize).min(CELLS.0 - 1);
        all[cell] += 1;
        hits[cell] += u32::from(c);
    }
    let mut chart = ChartBuilder::on(&map_area)
        .margin(6)
        .x_label_area_size(34)
        .y_label_area_size(40)
        .build_cartesian_2d(0f32..1f32, 0f32..1f32)
        .map_err(err)?;
    let (x_desc, y_desc) = if d == 3 { ("longitude", "height") } else { ("θ₁", "sin²ψ") };
    chart.configure_mesh().disable_mesh().x_labels(3).y_labels(3).x_desc(x_desc).y_desc(y_desc).draw().map_err(err)?;
    let (w, h) = (1.0 / CELLS.0 as f32, 1.0 / CELLS.1 as f32);
    chart
        .draw_series((0..CELLS.0 * CELLS.1).filter(|&k| all[k] > 0).map(|k| {
            let (x, y) = ((k % CELLS.0) as f32 * w, (k / CELLS.0) as f32 * h);
            let share = hits[k] as f32 / all[k] as f32;
            Rectangle::new([(x, y), (x + w, y + h)], ViridisRGB.get_color_normalized(share, 0.0, 1.0).filled())
        }))
        .map_err(err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::wrap;

    #[test]
    fn a_title_is_wrapped_at_spaces_within_the_width() {
        let lines = wrap("surface-4d, seed 0: 64 deployment episodes per design, deterministic policy", 41);
        assert_eq!(lines, ["surface-4d, seed 0: 64 deployment", "episodes per design, deterministic policy"]);
        assert!(lines.iter().all(|l| l.chars().count() <= 41));
        assert_eq!(wrap("short", 41), ["short"]);
        assert_eq!(wrap("a verylongword b", 4), ["a", "verylongword", "b"]);
    }
}
