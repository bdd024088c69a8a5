//! Sending a blueprint whose time series views have a set Y range. rerun 0.36's Rust blueprint
//! API cannot set it (`View::add_property` is crate-private; Python's `TimeSeriesView(axis_y=)`
//! can), so the blueprint is built as usual, its messages are taken from a memory stream, each
//! view's `ScalarAxis` property is logged into the same blueprint store, and the whole is sent
//! to the recording with its activation, as `Blueprint::send` would.
//!
//! Written here rather than with a crate: no crate sets rerun view properties from Rust.

use rerun::blueprint::{Blueprint, BlueprintActivation, ContainerLike};
use rerun::external::re_log_types::{BlueprintActivationCommand, LogMsg, StoreKind};
use rerun::{EntityPath, RecordingStream, RecordingStreamBuilder};

use crate::error::{Error, Result, ResultExt};

/// The blueprint path (`view/<id>`) of a view, for its properties.
pub fn view_path(view: &ContainerLike) -> Option<EntityPath> {
    match view {
        ContainerLike::View(v) => Some(v.blueprint_path()),
        _ => None,
    }
}

/// Send `blueprint` to `rec`, with each view of `ranges` (by its blueprint path) showing that
/// Y range `(low, high)` in its own units.
pub fn send(
    rec: &RecordingStream,
    blueprint: &Blueprint,
    ranges: &[(EntityPath, (f64, f64))],
    activation: BlueprintActivation,
) -> Result<()> {
    let app = rec
        .store_info()
        .map(|info| info.application_id().clone())
        .unwrap_or_else(|| "robossis".into());
    let (memory, storage) = RecordingStreamBuilder::new(app.clone())
        .memory()
        .environment("cannot build the layout")?;
    blueprint
        .send(&memory, activation)
        .environment("cannot build the layout")?;
    let messages = storage.take();
    let store = messages
        .iter()
        .find_map(|m| match m {
            LogMsg::SetStoreInfo(info) if info.info.store_id.kind() == StoreKind::Blueprint => {
                Some(info.info.store_id.clone())
            }
            _ => None,
        })
        .ok_or_else(|| Error::environment("the layout has no blueprint store"))?;
    let mut layout: Vec<LogMsg> = messages
        .into_iter()
        .filter(|m| m.store_id() == &store && !matches!(m, LogMsg::BlueprintActivationCommand(_)))
        .collect();
    let (axes, axes_storage) = RecordingStreamBuilder::new(app)
        .recording_id(store.recording_id().clone())
        .blueprint()
        .memory()
        .environment("cannot build the layout")?;
    axes.set_time_sequence("blueprint", 0);
    for (path, (low, high)) in ranges {
        axes.log(
            format!("{path}/ScalarAxis"),
            &rerun::external::re_sdk_types::blueprint::archetypes::ScalarAxis::new()
                .with_range(rerun::components::Range1D::new(*low, *high)),
        )?;
    }
    layout.extend(
        axes_storage
            .take()
            .into_iter()
            .filter(|m| m.store_id() == &store && !matches!(m, LogMsg::SetStoreInfo(_))),
    );
    rec.send_blueprint(
        layout,
        BlueprintActivationCommand {
            blueprint_id: store,
            make_active: activation.make_active,
            make_default: activation.make_default,
        },
    );
    Ok(())
}
