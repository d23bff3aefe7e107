//! The layout a recording opens in: a Rerun blueprint sent with the recording, with
//! every chart's time axis set to the whole timeline.

use rerun::RecordingStream;
use rerun::blueprint::components::{PanelState, PlayState};
use rerun::blueprint::{
    Blueprint, BlueprintPanel, ContainerLike, Horizontal, SelectionPanel, Spatial2DView, TimePanel, TimeSeriesView,
    Vertical,
};

use super::APPLICATION_ID;
use crate::error::RunError;
use crate::metrics::{Metric, Scenario, Unit};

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
pub(crate) fn send_layout(rec: &RecordingStream, layout: Blueprint, charts: &[String]) -> Result<(), RunError> {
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
pub(crate) fn opening_at_the_end(root: impl Into<ContainerLike>, timeline: &str) -> Blueprint {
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
