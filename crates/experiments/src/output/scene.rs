//! The static picture of a run, computed once and drawn by both the PNG figures
//! ([`crate::output::figures`]) and the Rerun recording ([`crate::output::record`]): the `U` heat
//! map, the level set `U = U_mid`, the band edges `U = U_mid ± ε_band`, the shaping
//! field as arrows, and the goal disc.

use boxworld::TaskConfig;
use glam::Vec2;
use metrics::Scenario;
use oracle::{AnyOracle, LevelSetGrid, Oracle, Polyline, extract_level_set};
use shaping::Shaping;

use crate::train::{Experiment, RunError};

/// What a figure or a recording draws behind the trajectories, in the unit square.
#[derive(Debug, Clone)]
pub struct Scene {
    /// The oracle.
    pub oracle: AnyOracle,
    /// `U_mid`.
    pub u_mid: f32,
    /// `ε_band`.
    pub band: f32,
    /// Heat-map resolution (cells per axis).
    pub resolution: usize,
    /// `U` at the cell centres, row `j` at `y = (j + ½)/resolution` (row-major,
    /// `y` increasing).
    pub heat: Vec<f32>,
    /// The largest value of `heat` (the colour scale's top).
    pub heat_max: f32,
    /// The level set `U = U_mid`.
    pub level_set: Vec<Polyline>,
    /// The band's edges, `U = U_mid − ε_band` and `U = U_mid + ε_band`.
    pub band_edges: Vec<Polyline>,
    /// Arrows of the shaping field `F(s)` (origin, vector scaled for drawing);
    /// empty for designs without one.
    pub arrows: Vec<(Vec2, Vec2)>,
    /// The goal disc (centre, radius) of a goal-directed task.
    pub goal: Option<(Vec2, f32)>,
    /// The scenario: which metrics the pictures chart.
    pub scenario: Scenario,
}

impl Scene {
    /// Builds the scene of `experiment` with a `resolution`² heat map and an
    /// `arrows_per_axis`² grid of field arrows.
    pub fn new(experiment: &Experiment, resolution: usize, arrows_per_axis: usize) -> Result<Self, RunError> {
        let run = experiment.config();
        let oracle = experiment.oracle().clone();
        let u_mid = run.u_mid();
        let band = run.metrics.band;
        let cell = 1.0 / resolution as f32;
        let heat: Vec<f32> = (0..resolution * resolution)
            .map(|k| {
                let (i, j) = (k % resolution, k / resolution);
                oracle.value(&[(i as f32 + 0.5) * cell, (j as f32 + 0.5) * cell])
            })
            .collect();
        let heat_max = heat.iter().copied().fold(0.0_f32, f32::max);
        let grid = LevelSetGrid::unit_square(256);
        let level_set = extract_level_set(&oracle, u_mid, &grid)?;
        let mut band_edges = Vec::new();
        for level in [u_mid - band, u_mid + band] {
            // A band edge above the oracle's maximum (or at or below 0) is empty.
            if level > 0.0 && level < heat_max {
                band_edges.extend(extract_level_set(&oracle, level, &grid)?);
            }
        }
        let arrows = match experiment.shaping() {
            Shaping::VectorField(field) if arrows_per_axis > 0 => {
                let step = 1.0 / arrows_per_axis as f32;
                let points: Vec<(Vec2, Vec2)> = (0..arrows_per_axis * arrows_per_axis)
                    .map(|k| {
                        let s =
                            Vec2::new((k % arrows_per_axis) as f32 + 0.5, (k / arrows_per_axis) as f32 + 0.5) * step;
                        let (u, g) = oracle.value_grad_2d(s);
                        (s, field.field_2d(u, g))
                    })
                    .collect();
                // Arrows are drawn with a length that grows with √‖F‖ (so that the
                // weak far field stays visible) and never reaches the next grid
                // point: √(‖F‖ / max‖F‖) of 0.9 grid steps.
                let longest = points.iter().map(|(_, f)| f.length()).fold(0.0_f32, f32::max);
                let drawn = |f: Vec2| f.normalize_or_zero() * (0.9 * step * (f.length() / longest).sqrt());
                if longest > 0.0 { points.into_iter().map(|(s, f)| (s, drawn(f))).collect() } else { Vec::new() }
            }
            _ => Vec::new(),
        };
        let goal = match &run.env.task {
            TaskConfig::GoalDirected { center, radius, .. } => Some((Vec2::from(*center), *radius)),
            TaskConfig::PureExploration => None,
        };
        Ok(Self {
            oracle,
            u_mid,
            band,
            resolution,
            heat,
            heat_max,
            level_set,
            band_edges,
            arrows,
            goal,
            scenario: run.scenario(),
        })
    }

    /// A closed polygon around the goal disc (for drawing), if there is one.
    pub fn goal_outline(&self, segments: usize) -> Option<Vec<Vec2>> {
        self.goal.map(|(c, r)| {
            (0..=segments)
                .map(|k| c + Vec2::from_angle(k as f32 / segments as f32 * std::f32::consts::TAU) * r)
                .collect()
        })
    }
}

/// The points of a polyline to draw, with a closed loop's first point repeated at
/// the end.
pub fn drawn_points(p: &Polyline) -> Vec<Vec2> {
    let mut v = p.points.clone();
    if p.closed && !v.is_empty() {
        v.push(v[0]);
    }
    v
}
