//! The frontier loop's Rerun recording.

use std::path::Path;

use oracle::{LevelSetGrid, extract_level_set};
use plotters::style::colors::colormaps::{ColorMap, ViridisRGB};
use rerun::blueprint::{ContainerLike, Horizontal, Spatial2DView, TimeSeriesView, Vertical};

use super::{LoopConfig, Round};
use crate::error::RunError;
use crate::output::record::{
    LEVEL_SET_COLOR, color, file_recording, log_unit_image, opening_at_the_end, send_layout, side, to_points,
};
use crate::output::scene::drawn_points;

/// The frontier loop's recording (`docs/frontier-loop.md`): on the `round`
/// timeline, for each design, the simulator's true error `‖d − ĝ_k‖` as an image,
/// the edge of the known region `U_k = U_mid` (white) and the round's deployed
/// episodes (red); and the known area, the unsafe fraction and the bound's hit
/// rate of every design as charts. It opens at the last round, one map per
/// design side by side above the charts. Written to `path` through a temporary
/// file.
pub fn write(path: &Path, name: &str, config: &LoopConfig, designs: &[(&str, &[Round])]) -> Result<(), RunError> {
    let (file, rec) = file_recording(path, name)?;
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
        series("deployed steps past the bound", "bound_miss_fraction"),
        series("bound's hit rate over the box", "bound_hit_rate"),
    ];
    let root = Vertical::new([Horizontal::new(maps).into(), Horizontal::new(views).into()]).with_row_shares([2.0, 1.0]);
    let layout = opening_at_the_end(root, "round");
    send_layout(&rec, layout, &charts)?;
    let cells = 64;
    let center = |k: usize| super::deploy::cell_centre(k, cells);
    let top = (0..cells * cells).map(|k| config.world.drift(center(k)).length()).fold(f32::MIN_POSITIVE, f32::max);
    const SERIES: [[u8; 3]; 3] = [[214, 39, 40], [31, 119, 180], [44, 160, 44]];
    for (i, (design, rounds)) in designs.iter().enumerate() {
        // One colour per design in every chart, as in the PNG figure.
        for metric in ["known_area", "unsafe_fraction", "bound_miss_fraction", "bound_hit_rate"] {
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
                scalars.push(("bound_miss_fraction", m.bound_miss_fraction));
            }
            for (metric, x) in scalars {
                rec.log(format!("metrics/{metric}/{design}"), &rerun::Scalars::single(x))?;
            }
        }
    }
    file.write(rec)
}
