//! The live view's layout for Foxglove and Lichtblick (**Layouts → Import from file**),
//! made for one world: the 3D panel looks straight down on the world's bounds, +y up and
//! +x to the right, all of them in view; beside it the metrics' Plot, the Log of
//! `/events` and, when the view takes commands, the Parameters panel.
//!
//! How the apps read it (Lichtblick's `CameraStateSettings.ts`, the same in Foxglove
//! Studio): with `perspective` off the camera sits above `targetOffset` (in the followed
//! frame, `world`), turned about z by −`thetaOffset`, so 0° keeps +y up; `distance` is
//! the height of the view [m] and its width is `distance` × the panel's aspect ratio.
//! A panel's own title is the config key `foxglovePanelTitle` in Foxglove and
//! `lichtblickPanelTitle` in Lichtblick; both are set.
//!
//! `launch/foxglove/fluidswarm-layout.json` is this layout for `launch/scenarios/spread.toml`
//! (a test keeps them the same); `--layout-file` writes the one of the run's world.

use serde_json::{json, Value};

/// Room around the bounds, as a fraction of their larger side.
pub const MARGIN: f64 = 0.1;
/// The narrowest 3D panel (width / height) the whole world stays in view for: the
/// layout gives the panel 62 % of the window's width and all of its height, which on
/// common screens is wider than tall.
pub const MIN_ASPECT: f64 = 1.0;

/// The 3D panel's camera for `bounds` (`[x0, y0, x1, y1]`): centred, top-down, +y up.
pub fn camera(bounds: [f64; 4]) -> Value {
    let [x0, y0, x1, y1] = bounds;
    let (w, h) = ((x1 - x0).abs(), (y1 - y0).abs());
    let span = h.max(w / MIN_ASPECT);
    let distance = span + MARGIN * w.max(h);
    json!({
        "perspective": false,
        "distance": round(distance.max(1.0)),
        "phi": 0,
        "thetaOffset": 0,
        "targetOffset": [round((x0 + x1) / 2.0), round((y0 + y1) / 2.0), 0],
        "target": [0, 0, 0],
        "targetOrientation": [0, 0, 0, 1],
        "fovy": 45,
        "near": 0.5,
        "far": 5000
    })
}

/// Millimetres are enough for a camera, and keep the file readable.
fn round(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

/// A panel's title under both apps' keys.
fn titled(title: &str, mut config: Value) -> Value {
    if let Some(o) = config.as_object_mut() {
        o.insert("foxglovePanelTitle".into(), title.into());
        o.insert("lichtblickPanelTitle".into(), title.into());
    }
    config
}

/// The whole layout for a world of `bounds`; clicks go to `click_topic`, and the
/// Parameters panel is there only with `commands` (without them the apps show
/// "Connect to a ROS source" in it).
pub fn layout(bounds: [f64; 4], click_topic: &str, commands: bool) -> Value {
    let three_d = titled(
        "Swarm",
        json!({
            "followTf": "world",
            "followMode": "follow-position",
            "cameraState": camera(bounds),
            "scene": {},
            "transforms": {},
            "layers": {},
            "topics": {
                "/swarm/robots": { "visible": true },
                "/swarm/ranges": { "visible": false },
                "/swarm/links": { "visible": true },
                "/world/obstacles": { "visible": true },
                "/world/terrain": { "visible": true, "colorField": "height", "colorMode": "colormap" }
            },
            "publish": {
                "type": "point",
                "pointTopic": click_topic,
                "poseTopic": "/move_base_simple/goal",
                "poseEstimateTopic": "/initialpose",
                "poseEstimateXDeviation": 0.5,
                "poseEstimateYDeviation": 0.5,
                "poseEstimateThetaDeviation": 0.26179939
            }
        }),
    );
    let path = |p: &str| json!({ "value": p, "enabled": true, "timestampMethod": "receiveTime" });
    let plot = titled(
        "Swarm metrics",
        json!({
            "paths": [
                path("/metrics.coverage_m2"),
                path("/metrics.mean_speed"),
                path("/metrics.nearest_spacing"),
                path("/metrics.components")
            ],
            "showXAxisLabels": true,
            "showYAxisLabels": true,
            "showLegend": true,
            "legendDisplay": "floating",
            "isSynced": true,
            "xAxisVal": "timestamp"
        }),
    );
    let log = titled(
        "Events",
        json!({ "topicToRender": "/events", "searchTerms": [], "minLogLevel": 1 }),
    );
    let mut panels = json!({ "3D!swarm": three_d, "Plot!metrics": plot, "RosOut!events": log });
    let lower = if commands {
        panels["Parameters!ccl"] = titled("CCL parameters", json!({}));
        json!({
            "direction": "row",
            "first": "RosOut!events",
            "second": "Parameters!ccl",
            "splitPercentage": 50
        })
    } else {
        json!("RosOut!events")
    };
    json!({
        "configById": panels,
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": { "speed": 1 },
        "layout": {
            "direction": "row",
            "first": "3D!swarm",
            "second": {
                "direction": "column",
                "first": "Plot!metrics",
                "second": lower,
                "splitPercentage": 55
            },
            "splitPercentage": 62
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What the camera shows of the world: the view's half height and half width for a
    /// panel of `aspect`, around its centre.
    fn view(c: &Value, aspect: f64) -> [f64; 4] {
        let d = c["distance"].as_f64().expect("distance");
        let (cx, cy) = (
            c["targetOffset"][0].as_f64().expect("x"),
            c["targetOffset"][1].as_f64().expect("y"),
        );
        let (hw, hh) = (d * aspect / 2.0, d / 2.0);
        [cx - hw, cy - hh, cx + hw, cy + hh]
    }

    #[test]
    fn the_camera_shows_all_of_the_world_from_above_with_y_up_and_not_much_more() {
        for b in [
            [0.0, 0.0, 20.0, 20.0],
            [0.0, 0.0, 40.0, 8.0],
            [0.0, 0.0, 14.0, 8.0],
            [-10.0, -10.0, 10.0, 10.0],
            [0.0, 0.0, 6.0, 30.0],
        ] {
            let c = camera(b);
            assert_eq!(
                (c["thetaOffset"].as_f64(), c["phi"].as_f64()),
                (Some(0.0), Some(0.0))
            );
            assert_eq!(c["perspective"], false);
            for aspect in [MIN_ASPECT, 1.3, 1.8] {
                let v = view(&c, aspect);
                assert!(
                    v[0] <= b[0] && v[1] <= b[1] && v[2] >= b[2] && v[3] >= b[3],
                    "{b:?} at aspect {aspect}: the view {v:?} cuts it"
                );
            }
            // Not lost in the panel: the world fills at least 80 % of the view's height or
            // width on the narrowest panel.
            let v = view(&c, MIN_ASPECT);
            let fill = ((b[2] - b[0]) / (v[2] - v[0])).max((b[3] - b[1]) / (v[3] - v[1]));
            assert!(fill >= 0.8, "{b:?}: it fills {fill:.2} of the view");
        }
        // The layout this module documents as +x up (thetaOffset 90) is not what it makes.
        assert_ne!(camera([0.0, 0.0, 20.0, 20.0])["thetaOffset"], 90);
    }

    #[test]
    fn titles_are_under_both_apps_keys_and_parameters_only_with_commands() {
        let l = layout([0.0, 0.0, 20.0, 20.0], "/clicked_point", true);
        let panels = l["configById"].as_object().expect("panels");
        assert_eq!(panels.len(), 4);
        for (id, p) in panels {
            for key in ["foxglovePanelTitle", "lichtblickPanelTitle"] {
                assert!(
                    p[key].as_str().is_some_and(|t| !t.is_empty()),
                    "{id}: {key}"
                );
            }
            assert!(p.get("title").is_none(), "{id}: a key neither app reads");
        }
        let without = layout([0.0, 0.0, 20.0, 20.0], "/goal", false);
        assert!(without["configById"].get("Parameters!ccl").is_none());
        assert_eq!(without["layout"]["second"]["second"], "RosOut!events");
        assert_eq!(
            without["configById"]["3D!swarm"]["publish"]["pointTopic"],
            "/goal"
        );
    }

    #[test]
    fn the_layout_in_launch_foxglove_is_the_one_for_the_spread_scenario() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../launch");
        let text = std::fs::read_to_string(dir.join("foxglove/fluidswarm-layout.json"))
            .expect("the shipped layout");
        let shipped: Value = serde_json::from_str(&text).expect("JSON");
        let scenario = fluidswarm_scenario::Scenario::load(&dir.join("scenarios/spread.toml"), &[])
            .expect("spread.toml");
        let bounds = scenario.resolved_bounds().expect("bounds");
        let made = layout(bounds, "/clicked_point", true);
        if std::env::var_os("FLUIDSWARM_BLESS").is_some() {
            let pretty = serde_json::to_string_pretty(&made).expect("JSON");
            std::fs::write(dir.join("foxglove/fluidswarm-layout.json"), pretty + "\n")
                .expect("written");
            return;
        }
        assert_eq!(
            shipped, made,
            "launch/foxglove/fluidswarm-layout.json is not layout() for spread.toml; \
             FLUIDSWARM_BLESS=1 cargo test -p fluidswarm-viewer layout writes it"
        );
    }
}
