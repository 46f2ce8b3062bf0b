//! Helpers shared by the world's integration tests.
#![allow(dead_code)]

use std::path::Path;

use fluidswarm_fdl::{FlowVars, FluidParams, Strain};
use fluidswarm_protocol::{Authority, Broadcast, RobotOutput};
use fluidswarm_scenario::Scenario;
use fluidswarm_world::Sim;

/// A fresh empty directory under the system temp dir, removed when dropped.
pub fn temp_dir(tag: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("fluidswarm-world-{tag}-"))
        .tempdir()
        .expect("temp dir")
}

/// Write a grayscale image (rows top to bottom) as PNG or BMP, by the extension.
pub fn write_gray(path: &Path, width: u32, height: u32, gray: &[u8]) {
    let img = image::GrayImage::from_raw(width, height, gray.to_vec()).expect("size");
    if path.extension().is_some_and(|e| e == "bmp") {
        image::DynamicImage::ImageLuma8(img)
            .to_rgb8()
            .save(path)
            .expect("write bmp");
    } else {
        img.save(path).expect("write png");
    }
}

/// A scenario from TOML text (paths relative to `base`).
pub fn scenario_in(text: &str, base: &Path) -> Scenario {
    Scenario::from_toml_str(text, base, "test.toml", &[]).expect("valid scenario")
}

/// A scenario from TOML text.
pub fn scenario(text: &str) -> Scenario {
    scenario_in(text, Path::new("."))
}

/// An open walled arena `[0,0,w,h]` with `robots` listed robots at `points` and the given
/// extra TOML (radio, fluid …) appended.
pub fn arena(w: f64, h: f64, points: &[[f64; 2]], extra: &str) -> Scenario {
    let pts: Vec<String> = points
        .iter()
        .map(|p| format!("[{:?}, {:?}]", p[0], p[1]))
        .collect();
    scenario(&format!(
        "duration = 10.0\ndt = 0.05\nseed = 7\n\
         [world]\nbounds = [0.0, 0.0, {w:?}, {h:?}]\n\
         [robots]\ncount = {}\nplacement = {{ kind = \"list\", points = [{}] }}\n{extra}",
        points.len(),
        pts.join(", ")
    ))
}

/// A broadcast whose density carries `marker`: an honest one of the default parameters
/// (p = ρRT at T = T_amb), so the world relays it.
pub fn broadcast(marker: f64, velocity: [f64; 2], comm_radius: f64) -> Broadcast {
    let p = FluidParams::default();
    Broadcast {
        flow: FlowVars {
            density: marker,
            pressure: fluidswarm_fdl::sph::pressure(&p, marker, p.ambient_temperature),
            strain: Strain::default(),
            temperature: p.ambient_temperature,
        },
        velocity,
        mass: 1.0,
        viscosity: 0.0,
        smoothing_length: 0.8,
        comm_radius,
        param_version: 0,
        param_epoch: 0,
    }
}

/// Let the bodies of `sim` move as the tests command them: V_max and a_max at the top of
/// their ranges (100 m/s, 1000 m/s²), so that a test of the world's mechanics can jump a
/// body to a speed in one tick. Radii stay the scenario's.
pub fn lenient(sim: &mut Sim) {
    let mut p = sim.authority().params(0).clone();
    p.max_speed = 100.0;
    p.max_accel = 1000.0;
    sim.set_authority(Authority::new(p));
}

/// An output of robot `id` at `tick`.
pub fn output(id: u32, tick: u64, velocity: [f64; 2], b: Broadcast) -> RobotOutput {
    RobotOutput::new(id, tick, velocity, b)
}
