//! The layout hil-bench sends with every recording: y, theta and u over the whole run; the same
//! three zoomed to the settled part (where Coulomb friction's stable fluctuation shows); the
//! cart-pole; latencies and the MPC's time; deadline events.
//!
//! Rerun 0.36's Rust blueprint API has no time range for a time-series view, so the blueprint
//! is written with the blueprint archetypes themselves, as the SDK does internally.

use anyhow::{Context, Result};
use rerun::RecordingStream;
use rerun::datatypes::{Bool, TimeInt, TimeRange, TimeRangeBoundary, Utf8, Uuid, VisibleTimeRange};
use rerun::external::re_log_types::{BlueprintActivationCommand, LogMsg, RecordingId};
use rerun::external::re_sdk_types::blueprint::archetypes::{
    ContainerBlueprint, DataframeQuery, TimePanelBlueprint, ViewBlueprint, ViewContents, ViewportBlueprint,
    VisibleTimeRanges,
};
use rerun::external::re_sdk_types::blueprint::components::{
    AutoLayout, AutoViews, ContainerKind, IncludedContent, QueryExpression, RootContainer, ViewClass,
};

/// One view of the layout.
struct View {
    class: &'static str,
    name: String,
    origin: &'static str,
    contents: Vec<String>,
    /// Only this part of `sim_time`, s.
    zoom_s: Option<(f64, f64)>,
    /// The timeline a table view lists its rows by.
    table_timeline: Option<&'static str>,
}

impl crate::Recorder {
    /// Queues the layout for a recording whose entities sit under `prefix`; `settled_s` is the
    /// part of the run to zoom into (the paper's 6-10 s); a real-time run (`live`) adds its
    /// missed deadlines and latency percentiles.
    pub fn layout(&self, prefix: &str, settled_s: (f64, f64), live: bool) {
        let prefix = prefix.to_owned();
        self.batch(move |stream| send(stream, &prefix, settled_s, live));
    }
}

fn send(stream: &RecordingStream, prefix: &str, settled_s: (f64, f64), live: bool) -> Result<()> {
    let series = |name: &str, paths: &[&str], zoom_s| View {
        class: "TimeSeries",
        name: name.into(),
        origin: "/",
        contents: paths.iter().map(|p| format!("+ /{prefix}{p}")).collect(),
        zoom_s,
        table_timeline: None,
    };
    let zoom = Some(settled_s);
    let (from, to) = settled_s;
    let mut rows: Vec<Vec<View>> = vec![
        vec![
            series("y (m)", &["plant/y"], None),
            series("θ (rad)", &["plant/theta"], None),
            series("u (N)", &["control/u", "control/u_applied"], None),
        ],
        vec![
            series(&format!("y, {from}-{to} s"), &["plant/y"], zoom),
            series(&format!("θ, {from}-{to} s"), &["plant/theta"], zoom),
            series(&format!("u, {from}-{to} s"), &["control/u", "control/u_applied"], zoom),
        ],
        vec![
            View {
                class: "2D",
                name: "cart-pole".into(),
                origin: "/",
                contents: vec![format!("+ /{prefix}cartpole/**")],
                zoom_s: None,
                table_timeline: None,
            },
            series("latency (µs)", &["latency/**", "mpc/solve_us"], None),
            series("friction (N)", &["plant/friction/**"], None),
        ],
    ];
    if live {
        rows.push(vec![
            View {
                class: "TextLog",
                name: "events".into(),
                origin: "/",
                contents: vec!["+ /events".into()],
                zoom_s: None,
                table_timeline: None,
            },
            View {
                class: "Dataframe",
                name: "latency percentiles (µs, by quantile ppm)".into(),
                origin: "/",
                contents: vec!["+ /histograms/**".into()],
                zoom_s: None,
                table_timeline: Some(crate::QUANTILE_TIME),
            },
        ]);
    }

    let application =
        stream.store_info().map(|info| info.application_id().clone()).context("the recording has no store info")?;
    let (blueprint, storage) = rerun::RecordingStreamBuilder::new(application)
        .recording_id(RecordingId::random())
        .blueprint()
        .memory()
        .context("opening the blueprint")?;
    blueprint.set_time_sequence("blueprint", 0);
    let mut next_id = 0u8;
    let mut id = || {
        next_id += 1;
        let mut bytes = *b"pendulum-hil-bp\0";
        bytes[15] = next_id;
        Uuid { bytes }
    };
    let mut row_paths = Vec::new();
    for row in rows {
        let mut view_paths = Vec::new();
        for view in row {
            let path = format!("view/{}", uuid_text(&id()));
            blueprint.log(
                format!("{path}/ViewContents"),
                &ViewContents::new(view.contents.iter().map(|q| QueryExpression(q.clone().into()))),
            )?;
            blueprint.log(
                path.as_str(),
                &ViewBlueprint::new(ViewClass(view.class.into()))
                    .with_display_name(view.name.as_str())
                    .with_space_origin(view.origin),
            )?;
            if let Some((from_s, to_s)) = view.zoom_s {
                let ns = |s: f64| TimeInt((s * 1e9).round() as i64);
                let range = VisibleTimeRange {
                    timeline: Utf8(crate::SIM_TIME.into()),
                    range: TimeRange {
                        start: TimeRangeBoundary::Absolute(ns(from_s)),
                        end: TimeRangeBoundary::Absolute(ns(to_s)),
                    },
                };
                blueprint.log(format!("{path}/VisibleTimeRanges"), &VisibleTimeRanges::new([range]))?;
            }
            if let Some(timeline) = view.table_timeline {
                blueprint.log(format!("{path}/DataframeQuery"), &DataframeQuery::new().with_timeline(timeline))?;
            }
            view_paths.push(path);
        }
        let row_id = id();
        let row_path = format!("container/{}", uuid_text(&row_id));
        blueprint.log(
            row_path.as_str(),
            &ContainerBlueprint::new(ContainerKind::Horizontal)
                .with_contents(view_paths.iter().map(|p| IncludedContent(p.as_str().into()))),
        )?;
        row_paths.push(row_path);
    }
    let root = id();
    blueprint.log(
        format!("container/{}", uuid_text(&root)),
        &ContainerBlueprint::new(ContainerKind::Vertical)
            .with_contents(row_paths.iter().map(|p| IncludedContent(p.as_str().into()))),
    )?;
    // The time panel opens on sim_time, not on whichever timeline the viewer happens to pick.
    blueprint.log("time_panel", &TimePanelBlueprint::new().with_timeline(crate::SIM_TIME))?;
    blueprint.log(
        "viewport",
        &ViewportBlueprint::new()
            .with_root_container(RootContainer(root))
            .with_auto_layout(AutoLayout(Bool(false)))
            .with_auto_views(AutoViews(Bool(false))),
    )?;
    blueprint.flush_blocking().map_err(|e| anyhow::anyhow!("flushing the blueprint: {e}"))?;
    let messages = storage.take();
    let blueprint_id = messages
        .iter()
        .find_map(|m| match m {
            LogMsg::SetStoreInfo(info) => Some(info.info.store_id.clone()),
            _ => None,
        })
        .context("the blueprint has no store info")?;
    let activation = BlueprintActivationCommand { blueprint_id, make_active: true, make_default: true };
    stream.send_blueprint(messages, activation);
    Ok(())
}

fn uuid_text(id: &Uuid) -> String {
    let b = &id.bytes;
    let hex = |r: std::ops::Range<usize>| b[r].iter().map(|x| format!("{x:02x}")).collect::<String>();
    format!("{}-{}-{}-{}-{}", hex(0..4), hex(4..6), hex(6..8), hex(8..10), hex(10..16))
}
