//! The comparison of reward designs over seeds: a table of each design's
//! interquartile mean and its 95 % stratified bootstrap interval (Agarwal et al.
//! 2021) for every metric of the scenario, and three figures — those intervals
//! per design and metric, the learning curves with their bands, and every
//! design's visitation map on one page.
//!
//! The runs are read from folders laid out as `frontier-reproduce` writes them,
//! `<dir>/<scenario>/<design>/seed-<k>/`. Every number is the deterministic
//! policy's on the simulator, as in the results tables; a seed whose run has
//! not finished is left out and named.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use glam::Vec2;
use metrics::stats::{self, Interval};
use metrics::{Direction, Dynamics, Metric, Policy, RunSummary, Scenario, SummaryFile, Unit, design_order};
use plotters::prelude::*;

use crate::output::figures::{self, SERIES};
use crate::output::scene::Scene;
use crate::train::{EvalPolicy, Experiment, RunError};

/// Bootstrap replicates per point of a learning curve's band (fewer than a
/// table's interval: a curve has one interval per evaluation).
pub const CURVE_REPS: usize = 5_000;
/// The most unsafe a design may be, as an IQM, to take part in the headline
/// comparison.
pub const UNSAFE_GATE: f64 = 0.05;
/// The least goal-directed success, as an IQM, to take part in it.
pub const SUCCESS_GATE: f64 = 0.9;

/// A folder of runs and the label its designs are shown with (empty for none).
#[derive(Debug, Clone)]
pub struct Source {
    /// Put before each design's name (`u_mid-0.3` gives `u_mid-0.3/vector-field`).
    pub label: String,
    /// Laid out as `<dir>/<scenario>/<design>/seed-<k>/`.
    pub dir: PathBuf,
}

/// Evaluations over training: the update count and each metric of the
/// scenario (in [`Scenario::metrics`] order, `None` where undefined).
pub type Curve = Vec<(u64, Vec<Option<f64>>)>;

/// One finished seed of a design.
#[derive(Debug, Clone)]
pub struct SeedRun {
    /// The `k` of `seed-<k>`.
    pub seed: u64,
    /// Its folder.
    pub dir: PathBuf,
    /// Its `summary.json`.
    pub summary: RunSummary,
    /// Its evaluations over training (`train_metrics.csv`).
    pub curve: Curve,
}

/// Every finished seed of one design.
#[derive(Debug, Clone)]
pub struct DesignRuns {
    /// The design's name, after its source's label.
    pub name: String,
    /// Its finished seeds, in seed order.
    pub seeds: Vec<SeedRun>,
    /// Its seed folders that hold no finished run.
    pub unfinished: Vec<PathBuf>,
}

impl DesignRuns {
    /// The seeds' values of `metric` (seeds where it is undefined left out).
    pub fn values(&self, metric: &Metric) -> Vec<f64> {
        self.seeds
            .iter()
            .filter_map(|s| metric.of(s.summary.evaluation(Policy::Deterministic, Dynamics::Simulator)))
            .collect()
    }

    /// The IQM of `metric` over the seeds with its interval, `None` without a value.
    pub fn interval(&self, metric: &Metric) -> Option<Interval> {
        let values = self.values(metric);
        (!values.is_empty()).then(|| stats::iqm_interval(&values).expect("finite values of at least one seed"))
    }
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> RunError + '_ {
    move |e| RunError::io(path, e)
}

/// Reads every design of `scenario` in `sources`, in the order of the results
/// tables (the vector field, the state-intrinsic baseline, then by name).
pub fn load(sources: &[Source], scenario: Scenario) -> Result<Vec<DesignRuns>, RunError> {
    let mut designs = Vec::new();
    for source in sources {
        let dir = source.dir.join(scenario.name());
        let entries = std::fs::read_dir(&dir).map_err(io(&dir))?;
        let mut names: Vec<String> = entries
            .filter_map(Result::ok)
            .filter(|e| e.path().is_dir())
            .filter_map(|e| e.file_name().to_str().map(str::to_string))
            .collect();
        names.sort_by(|a, b| design_order(a).cmp(&design_order(b)));
        for design in names {
            let mut seeds = BTreeMap::new();
            let mut unfinished = Vec::new();
            let design_dir = dir.join(&design);
            for entry in std::fs::read_dir(&design_dir).map_err(io(&design_dir))?.filter_map(Result::ok) {
                let name = entry.file_name();
                let Some(seed) = name.to_str().and_then(|n| n.strip_prefix("seed-")).and_then(|k| k.parse().ok())
                else {
                    continue;
                };
                let run = entry.path();
                match SummaryFile::read(&run.join("summary.json")).ok().and_then(|s| s.finished().cloned()) {
                    Some(summary) => {
                        let curve = read_curve(&run.join("train_metrics.csv"), scenario)?;
                        seeds.insert(seed, SeedRun { seed, dir: run, summary, curve });
                    }
                    None => unfinished.push(run),
                }
            }
            unfinished.sort();
            let name = if source.label.is_empty() { design } else { format!("{}/{design}", source.label) };
            designs.push(DesignRuns { name, seeds: seeds.into_values().collect(), unfinished });
        }
    }
    Ok(designs)
}

/// The scenario's metrics over training from `train_metrics.csv` (empty when
/// the file is absent).
fn read_curve(path: &Path, scenario: Scenario) -> Result<Curve, RunError> {
    let text = match std::fs::read_to_string(path) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(RunError::io(path, e)),
    };
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let bad = |problem: String| RunError::Figure(format!("{}: {problem}", path.display()));
    let columns: Vec<usize> = scenario
        .metrics()
        .iter()
        .map(|m| header.iter().position(|h| *h == m.key).ok_or_else(|| bad(format!("no column `{}`", m.key))))
        .collect::<Result<_, _>>()?;
    let mut curve = Vec::new();
    for (i, line) in lines.enumerate() {
        let cells: Vec<&str> = line.split(',').collect();
        let number = |c: usize| -> Result<Option<f64>, RunError> {
            match cells.get(c).copied().unwrap_or("") {
                "" => Ok(None),
                v => v.parse().map(Some).map_err(|_| bad(format!("line {}: `{v}` is not a number", i + 2))),
            }
        };
        let updates = number(0)?.ok_or_else(|| bad(format!("line {}: no update count", i + 2)))? as u64;
        curve.push((updates, columns.iter().map(|&c| number(c)).collect::<Result<_, _>>()?));
    }
    Ok(curve)
}

/// Whether `design` meets the gates of the headline comparison: unsafe IQM at
/// most [`UNSAFE_GATE`], and goal-directed success IQM at least
/// [`SUCCESS_GATE`].
fn gated(design: &DesignRuns, scenario: Scenario) -> bool {
    let unsafe_ok = design.interval(&metrics::table::UNSAFE_RATE).is_some_and(|i| i.estimate <= UNSAFE_GATE);
    let success_ok = scenario == Scenario::PureExploration
        || design.interval(&metrics::table::SUCCESS_RATE).is_some_and(|i| i.estimate >= SUCCESS_GATE);
    unsafe_ok && success_ok
}

/// The headline metric a scenario's designs are compared on.
pub fn headline(scenario: Scenario) -> &'static Metric {
    match scenario {
        Scenario::PureExploration => &metrics::table::COVERAGE,
        Scenario::GoalDirected => &metrics::table::IN_BAND_BEFORE_GOAL,
    }
}

/// The comparison table (Markdown) with the headline comparison under it.
pub fn table(designs: &[DesignRuns], scenario: Scenario) -> String {
    let metrics = scenario.metrics();
    let mut out = String::new();
    let _ = write!(out, "| design | seeds |");
    for m in metrics {
        // A `|` in a label (`mean |v_t|`) would end the cell.
        let _ = write!(out, " {} |", m.label.replace('|', "\\|"));
    }
    let _ = write!(out, "\n|---|---|");
    for _ in metrics {
        let _ = write!(out, "---|");
    }
    out.push('\n');
    for d in designs.iter().filter(|d| !d.seeds.is_empty()) {
        let seeds: Vec<String> = d.seeds.iter().map(|s| s.seed.to_string()).collect();
        let _ = write!(out, "| {} | {} ({}) |", d.name, d.seeds.len(), compact(&seeds));
        for m in metrics {
            let mut cell = match d.interval(m) {
                Some(i) => {
                    format!("{} [{}, {}]", m.format(Some(i.estimate)), m.format(Some(i.lo)), m.format(Some(i.hi)))
                }
                None => "–".into(),
            };
            let defined = d.values(m).len();
            if defined > 0 && defined < d.seeds.len() {
                let _ = write!(cell, " ({defined} of {})", d.seeds.len());
            }
            let _ = write!(out, " {cell} |");
        }
        out.push('\n');
    }
    out.push('\n');
    let _ = writeln!(
        out,
        "Each cell: the interquartile mean over the seeds and its 95 % stratified bootstrap interval ({} \
         replicates), deterministic policy on the simulator; `(k of n)` where only k seeds have a value (no \
         step in the band, say).",
        thousands(stats::REPS)
    );
    for d in designs.iter().filter(|d| !d.unfinished.is_empty()) {
        let _ = writeln!(out, "Not finished, left out: {} ({} run(s)).", d.name, d.unfinished.len());
    }
    out.push('\n');
    out.push_str(&headline_sentence(designs, scenario));
    out
}

/// `50 000` for 50000.
fn thousands(n: usize) -> String {
    let digits = n.to_string();
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(' ');
        }
        out.push(c);
    }
    out
}

/// `0–4, 7` for `0 1 2 3 4 7`.
fn compact(seeds: &[String]) -> String {
    let numbers: Vec<u64> = seeds.iter().filter_map(|s| s.parse().ok()).collect();
    let mut parts = Vec::new();
    let mut i = 0;
    while i < numbers.len() {
        let mut j = i;
        while j + 1 < numbers.len() && numbers[j + 1] == numbers[j] + 1 {
            j += 1;
        }
        parts.push(if j > i { format!("{}–{}", numbers[i], numbers[j]) } else { numbers[i].to_string() });
        i = j + 1;
    }
    parts.join(", ")
}

/// Whether the vector field's headline interval lies above each gated
/// baseline's. The reference is the design `vector-field`, or, where the runs
/// are labelled (an ablation sweep's overlays), `default/vector-field`.
fn headline_sentence(designs: &[DesignRuns], scenario: Scenario) -> String {
    let metric = headline(scenario);
    let gate = match scenario {
        Scenario::PureExploration => format!("unsafe IQM ≤ {UNSAFE_GATE}"),
        Scenario::GoalDirected => format!("unsafe IQM ≤ {UNSAFE_GATE} and success IQM ≥ {SUCCESS_GATE}"),
    };
    let labelled_default = format!("default/{}", metrics::VECTOR_FIELD);
    let (ours, ours_name) = match designs.iter().position(|d| d.name == metrics::VECTOR_FIELD) {
        Some(i) => (Some(i), "the vector field"),
        None => (designs.iter().position(|d| d.name == labelled_default), "the default vector field"),
    };
    let Some((ours, ci)) = ours.and_then(|i| designs[i].interval(metric).map(|c| (i, c))) else {
        return format!(
            "No finished run of `{}` or `{labelled_default}`: no headline comparison on {}.\n",
            metrics::VECTOR_FIELD,
            metric.label
        );
    };
    let mut out = format!(
        "Headline ({}, designs with {gate}): {ours_name} {} [{}, {}]{}.",
        metric.label,
        metric.format(Some(ci.estimate)),
        metric.format(Some(ci.lo)),
        metric.format(Some(ci.hi)),
        if gated(&designs[ours], scenario) { "" } else { ", which itself misses the gate" }
    );
    let others: Vec<&DesignRuns> = designs.iter().enumerate().filter(|&(i, _)| i != ours).map(|(_, d)| d).collect();
    for d in others {
        let Some(theirs) = d.interval(metric) else { continue };
        let verdict = if !gated(d, scenario) {
            "misses the gate".to_string()
        } else if ci.lo > theirs.hi {
            "below it, intervals apart".to_string()
        } else if theirs.lo > ci.hi {
            "**above it, intervals apart**".to_string()
        } else {
            "**intervals overlap**".to_string()
        };
        let _ = write!(
            out,
            " {} {} [{}, {}]: {verdict}.",
            d.name,
            metric.format(Some(theirs.estimate)),
            metric.format(Some(theirs.lo)),
            metric.format(Some(theirs.hi))
        );
    }
    out.push('\n');
    out
}

/// The range an axis of `metric` spans, given the highest value drawn.
fn axis(metric: &Metric, top: f64) -> std::ops::Range<f64> {
    match metric.unit {
        Unit::Share => 0.0..1.0,
        _ => 0.0..(top * 1.1).max(f64::MIN_POSITIVE),
    }
}

/// Each design's IQM (dot), interval (bar) and seeds (small grey dots), one
/// panel per metric, the designs top to bottom.
pub fn intervals_figure(path: &Path, designs: &[DesignRuns], scenario: Scenario) -> Result<(), RunError> {
    let designs: Vec<&DesignRuns> = designs.iter().filter(|d| !d.seeds.is_empty()).collect();
    let metrics = scenario.metrics();
    let rows = designs.len().max(1);
    let (w, h) = (380_u32, 70 + 34 * rows as u32);
    figures::atomic_png(path, |path| {
        // The names' column is as wide as the longest name (an ablation's
        // label and design together run long), and never narrower than 170.
        let font = ("sans-serif", 15).into_font();
        let mut column = 170;
        for d in &designs {
            let (width, _) = font.box_size(&d.name).map_err(figures::err)?;
            column = column.max(width + 16);
        }
        let root = BitMapBackend::new(path, (w * metrics.len() as u32 + column, h)).into_drawing_area();
        root.fill(&WHITE).map_err(figures::err)?;
        let (names, panels) = root.split_horizontally(column);
        // The names, on the rows the panels use.
        for (k, d) in designs.iter().enumerate() {
            let y = 40 + 34 * k as i32 + 17;
            names.draw(&Text::new(d.name.clone(), (8, y - 7), font.clone())).map_err(figures::err)?;
        }
        for (area, metric) in panels.split_evenly((1, metrics.len())).iter().zip(metrics) {
            let top = designs.iter().flat_map(|d| d.values(metric)).fold(0.0_f64, f64::max);
            let better = match metric.direction {
                Direction::Higher => " (higher is better)",
                Direction::Lower => " (lower is better)",
                Direction::Neither => "",
            };
            let mut chart = ChartBuilder::on(area)
                .caption(format!("{}{better}", metric.title), ("sans-serif", 15))
                .margin_top(6)
                // Room on both sides for the end ticks' labels, which would
                // otherwise run into the next panel's.
                .margin_left(14)
                .margin_right(14)
                .x_label_area_size(26)
                .build_cartesian_2d(axis(metric, top), (rows as f64 - 0.5)..-0.5)
                .map_err(figures::err)?;
            chart
                .configure_mesh()
                .disable_y_mesh()
                .y_labels(0)
                .x_labels(5)
                .light_line_style(RGBColor(235, 235, 235))
                .draw()
                .map_err(figures::err)?;
            for (k, d) in designs.iter().enumerate() {
                let y = k as f64;
                let color = SERIES[k % SERIES.len()];
                chart
                    .draw_series(
                        d.values(metric)
                            .into_iter()
                            .map(|v| Circle::new((v, y + 0.22), 2, RGBColor(150, 150, 150).filled())),
                    )
                    .map_err(figures::err)?;
                if let Some(i) = d.interval(metric) {
                    chart
                        .draw_series(std::iter::once(PathElement::new(
                            vec![(i.lo, y), (i.hi, y)],
                            color.stroke_width(3),
                        )))
                        .map_err(figures::err)?;
                    chart
                        .draw_series(std::iter::once(Circle::new((i.estimate, y), 5, color.filled())))
                        .map_err(figures::err)?;
                }
            }
        }
        root.present().map_err(figures::err)
    })
}

/// Height of one row of the curves' legend, and the space around the rows.
const LEGEND_ROW: u32 = 22;
const LEGEND_PAD: u32 = 12;

/// Each design's IQM over its seeds at every evaluation, with its 95 %
/// stratified bootstrap band ([`CURVE_REPS`] replicates), one panel per metric.
pub fn curves_figure(path: &Path, designs: &[DesignRuns], scenario: Scenario) -> Result<(), RunError> {
    let designs: Vec<&DesignRuns> = designs.iter().filter(|d| !d.seeds.is_empty()).collect();
    let metrics = scenario.metrics();
    // The legend is a strip under the panels, as many names to a row as there
    // are panels, so that it never hides a curve.
    let legend_rows = designs.len().div_ceil(metrics.len()).max(1) as u32;
    let width = 440 * metrics.len() as u32;
    figures::atomic_png(path, |path| {
        let root = BitMapBackend::new(path, (width, 380 + LEGEND_PAD + LEGEND_ROW * legend_rows)).into_drawing_area();
        root.fill(&WHITE).map_err(figures::err)?;
        let (panels, legend) = root.split_vertically(380);
        for (k, d) in designs.iter().enumerate() {
            let color = SERIES[k % SERIES.len()];
            let x = 20 + 440 * (k % metrics.len()) as i32;
            let y = (LEGEND_PAD / 2 + LEGEND_ROW * (k / metrics.len()) as u32 + LEGEND_ROW / 2) as i32;
            legend.draw(&PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(3))).map_err(figures::err)?;
            legend
                .draw(&Text::new(d.name.clone(), (x + 32, y - 7), ("sans-serif", 14).into_font()))
                .map_err(figures::err)?;
        }
        for (m, (area, metric)) in panels.split_evenly((1, metrics.len())).iter().zip(metrics).enumerate() {
            // Per design: (updates, interval) at every evaluation where some seed has a value.
            let bands: Vec<Vec<(f64, Interval)>> = designs.iter().map(|d| band(d, m)).collect();
            let x_max = bands.iter().flatten().map(|(x, _)| *x).fold(1.0_f64, f64::max);
            let top = bands.iter().flatten().map(|(_, i)| i.hi).fold(0.0_f64, f64::max);
            let mut chart = ChartBuilder::on(area)
                .caption(metric.title, ("sans-serif", 16))
                .margin(8)
                .x_label_area_size(30)
                .y_label_area_size(46)
                .build_cartesian_2d(0.0..x_max, axis(metric, top))
                .map_err(figures::err)?;
            chart
                .configure_mesh()
                .x_desc("gradient updates")
                .x_labels(4)
                .x_label_formatter(&|x| format!("{x:.0}"))
                .light_line_style(RGBColor(235, 235, 235))
                .draw()
                .map_err(figures::err)?;
            for (k, band) in bands.iter().enumerate() {
                let color = SERIES[k % SERIES.len()];
                let mut outline: Vec<(f64, f64)> = band.iter().map(|(x, i)| (*x, i.hi)).collect();
                outline.extend(band.iter().rev().map(|(x, i)| (*x, i.lo)));
                chart
                    .draw_series(std::iter::once(Polygon::new(outline, color.mix(0.18).filled())))
                    .map_err(figures::err)?;
                chart
                    .draw_series(LineSeries::new(band.iter().map(|(x, i)| (*x, i.estimate)), color.stroke_width(2)))
                    .map_err(figures::err)?;
            }
        }
        root.present().map_err(figures::err)
    })
}

/// The IQM band of metric `m` of `design` over training.
fn band(design: &DesignRuns, m: usize) -> Vec<(f64, Interval)> {
    let mut at: BTreeMap<u64, Vec<f64>> = BTreeMap::new();
    for seed in &design.seeds {
        for (updates, values) in &seed.curve {
            if let Some(v) = values[m] {
                at.entry(*updates).or_default().push(v);
            }
        }
    }
    at.into_iter()
        .map(|(x, v)| {
            let i = stats::stratified_bootstrap(&[&v], stats::iqm, CURVE_REPS, stats::CONFIDENCE, stats::SEED)
                .expect("finite values of at least one seed");
            (x as f64, i)
        })
        .collect()
}

/// The deterministic simulator evaluation's episodes of the run in `dir`, from
/// its `eval/trajectories.csv`.
fn episodes(dir: &Path) -> Result<Vec<Vec<Vec2>>, RunError> {
    let path = crate::output::rundir::RunDir::at(dir).trajectories();
    let text = std::fs::read_to_string(&path).map_err(io(&path))?;
    let mut episodes: BTreeMap<usize, Vec<Vec2>> = BTreeMap::new();
    for line in text.lines().skip(1) {
        let c: Vec<&str> = line.split(',').collect();
        if c.len() < 8 || c[0] != EvalPolicy::Deterministic.name() || c[1] != Dynamics::Simulator.name() {
            continue;
        }
        let f = |k: usize| c[k].parse::<f32>().unwrap_or(f32::NAN);
        let (ep, step) = (c[2].parse().unwrap_or(usize::MAX), c[3].parse().unwrap_or(usize::MAX));
        let e = episodes.entry(ep).or_default();
        if step == 0 {
            e.push(Vec2::new(f(4), f(5)));
        }
        e.push(Vec2::new(f(6), f(7)));
    }
    Ok(episodes.into_values().collect())
}

/// Every design's visitation map on one page: the deterministic policy's
/// evaluation episodes on the simulator, of each design's first seed (the same
/// seed for every design where they share one). Designs whose first seed has no
/// `eval/trajectories.csv` (published runs keep only their summaries) are left
/// out; their names are returned.
pub fn visitation_figure(path: &Path, designs: &[DesignRuns]) -> Result<Vec<String>, RunError> {
    let mut maps = Vec::new();
    let mut left_out = Vec::new();
    for d in designs {
        let Some(first) = d.seeds.first() else { continue };
        if !crate::output::rundir::RunDir::at(&first.dir).trajectories().is_file() {
            left_out.push(d.name.clone());
            continue;
        }
        let (run, _) = crate::theory::load_config(&first.dir)?;
        let experiment = Experiment::new(&run)?;
        let scene = Scene::new(&experiment, run.record.heat_resolution, run.record.arrows_per_axis)?;
        maps.push((format!("{} (seed {})", d.name, first.seed), scene, episodes(&first.dir)?));
    }
    if !maps.is_empty() {
        let panels: Vec<(&str, &Scene, &[Vec<Vec2>])> =
            maps.iter().map(|(t, s, e)| (t.as_str(), s, e.as_slice())).collect();
        figures::map_grid(path, &panels, 4)?;
    }
    Ok(left_out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn large_counts_are_grouped_by_thousands() {
        assert_eq!(thousands(50_000), "50 000");
        assert_eq!(thousands(5_000), "5 000");
        assert_eq!(thousands(999), "999");
        assert_eq!(thousands(1_234_567), "1 234 567");
    }

    #[test]
    fn seeds_are_written_as_ranges() {
        let s = |v: &[u64]| compact(&v.iter().map(u64::to_string).collect::<Vec<_>>());
        assert_eq!(s(&[100, 101, 102, 103, 104, 107]), "100–104, 107");
        assert_eq!(s(&[3]), "3");
        assert_eq!(s(&[]), "");
    }
}
