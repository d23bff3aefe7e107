//! The surface scenario's Rerun recording: for each deployment (a design, and a
//! plane schedule where there is one), a 3-D view of the level sphere's points
//! (yellow where a deployed state came within the coverage radius, grey where none
//! did) and the deployed trajectories, each episode coloured by its rotation plane
//! (episodes of one plane share a colour; with a fixed `W`, by episode). The views
//! sit side by side and the recording opens on them. In 4-D the views show the
//! first three coordinates.

use std::path::Path;

use rerun::blueprint::{ContainerLike, Horizontal, Spatial3DView};

use super::Deployment;
use crate::error::RunError;
use crate::output::record::{color, file_recording, opening_at_the_end, send_layout};

/// One view of the recording.
pub struct RecordPanel<'a> {
    /// The view's name and entity path (a plain name).
    pub label: String,
    /// What was deployed.
    pub deployment: &'a Deployment,
    /// The sphere's `M × d` points.
    pub points: &'a [f32],
    /// Whether each point was covered.
    pub covered: &'a [bool],
}

/// The colour of plane `k` of `n` (or of episode `k` of `n`): evenly spaced hues.
fn hue(k: usize, n: usize) -> [u8; 3] {
    let h = k as f32 / n.max(1) as f32 * 6.0;
    let x = 1.0 - (h % 2.0 - 1.0).abs();
    let (r, g, b) = match h as u32 {
        0 => (1.0, x, 0.0),
        1 => (x, 1.0, 0.0),
        2 => (0.0, 1.0, x),
        3 => (0.0, x, 1.0),
        4 => (x, 0.0, 1.0),
        _ => (1.0, 0.0, x),
    };
    [r, g, b].map(|c| (40.0 + 200.0 * c) as u8)
}

/// Writes the recording of `panels` to `path`, through a temporary file.
pub fn write(path: &Path, name: &str, panels: &[RecordPanel<'_>]) -> Result<(), RunError> {
    let (file, rec) = file_recording(path, name)?;
    let views: Vec<ContainerLike> = panels
        .iter()
        .map(|p| Spatial3DView::new(p.label.clone()).with_origin(format!("/{}", p.label)).into())
        .collect();
    send_layout(&rec, opening_at_the_end(Horizontal::new(views), "step"), &[])?;
    for p in panels {
        let d = p.deployment.dim;
        let three = |x: &[f32]| [x[0], x[1], x[2]];
        let (covered, open): (Vec<_>, Vec<_>) = p.points.chunks(d).zip(p.covered).partition(|(_, c)| **c);
        rec.log_static(
            format!("{}/sphere/covered", p.label),
            &rerun::Points3D::new(covered.iter().map(|(x, _)| three(x)))
                .with_radii([0.004])
                .with_colors([color([250, 220, 40])]),
        )?;
        rec.log_static(
            format!("{}/sphere/not_covered", p.label),
            &rerun::Points3D::new(open.iter().map(|(x, _)| three(x)))
                .with_radii([0.003])
                .with_colors([color([150, 150, 150])]),
        )?;
        // Episodes of one plane share a colour: the planes in order of first use.
        let mut seen: Vec<&[f32]> = Vec::new();
        let keys: Vec<usize> = (0..p.deployment.episodes.len())
            .map(|k| match p.deployment.planes.get(k) {
                Some(plane) => seen.iter().position(|q| *q == &plane[..]).unwrap_or_else(|| {
                    seen.push(plane);
                    seen.len() - 1
                }),
                None => k,
            })
            .collect();
        let n = if p.deployment.planes.is_empty() { keys.len() } else { seen.len() };
        rec.log_static(
            format!("{}/trajectories", p.label),
            &rerun::LineStrips3D::new(p.deployment.episodes.iter().map(|e| e.chunks(d).map(three).collect::<Vec<_>>()))
                .with_colors(keys.iter().map(|&k| color(hue(k, n))))
                .with_radii([0.0015]),
        )?;
    }
    file.write(rec)
}
