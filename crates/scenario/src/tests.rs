#![allow(clippy::unwrap_used)]

use std::path::Path;

use fluidswarm_fdl::{Compressibility, FlowMode, Guidance, KernelKind};

use super::*;

const FULL: &str = include_str!("../testdata/full.toml");

const MINIMAL: &str = "duration = 10\n[world]\nbounds = [0, 0, 20, 20]\n";

/// A fresh directory holding full.toml and a 100×100 px hills.png, removed when dropped.
fn full_dir(tag: &str) -> tempfile::TempDir {
    let tmp = tempfile::Builder::new()
        .prefix(&format!("fluidswarm-scenario-{tag}-"))
        .tempdir()
        .unwrap();
    let dir = tmp.path();
    let img = image::GrayImage::from_fn(100, 100, |x, _| image::Luma([(x * 2) as u8]));
    img.save(dir.join("hills.png")).unwrap();
    std::fs::write(dir.join("full.toml"), FULL).unwrap();
    tmp
}

fn minimal(overrides: &[&str]) -> Result<Scenario, ScenarioError> {
    let ov: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Scenario::from_toml_str(MINIMAL, Path::new("/nonexistent"), "min.toml", &ov)
}

fn err_of(text: &str, overrides: &[&str]) -> String {
    let ov: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Scenario::from_toml_str(text, Path::new("/nonexistent"), "t.toml", &ov)
        .expect_err("must be refused")
        .to_string()
}

#[test]
fn full_example_parses_every_section() {
    let tmp = full_dir("full");
    let dir = tmp.path();
    let s = Scenario::load(&dir.join("full.toml"), &[]).expect("full.toml loads");
    assert_eq!(s.name, "full");
    assert_eq!(s.description.as_deref(), Some("every section"));
    assert_eq!(s.duration, 40.0);
    assert_eq!(s.dt, 0.1);
    assert_eq!(s.fluid.dt, 0.1, "dt is copied into fluid.dt");
    assert_eq!(s.seed, 42);
    assert_eq!(s.clock, ClockMode::Realtime);
    assert_eq!(s.metrics_every, 1.0);
    assert_eq!(s.lockstep_timeout_ms, 500);
    assert_eq!(s.join_timeout_s, 10.0);
    assert_eq!(s.join_cap_s, Some(120.0));
    assert_eq!(s.base_dir, dir);

    let t = s.world.terrain.as_ref().unwrap();
    assert_eq!(t.image, dir.join("hills.png"), "image joined with base_dir");
    assert_eq!(t.metres_per_pixel, 0.5);
    assert_eq!(t.height_scale, 3.0);
    assert_eq!(
        s.world.bounds,
        Some([0.0, 0.0, 50.0, 50.0]),
        "bounds from the 100 px image at 0.5 m/px"
    );
    assert_eq!(s.world.max_inclination_deg, 30.0);
    assert!(!s.world.walls);
    assert_eq!(s.world.obstacles.len(), 3);
    assert_eq!(
        s.world.obstacles[0],
        ObstacleSpec::Circle {
            center: [40.0, 40.0],
            radius: 2.0
        }
    );
    assert_eq!(
        s.world.obstacles[1],
        ObstacleSpec::Segment {
            from: [0.0, 0.0],
            to: [10.0, 0.0]
        }
    );
    assert!(matches!(&s.world.obstacles[2], ObstacleSpec::Polygon { points } if points.len() == 3));

    assert_eq!(s.robots.count, 50);
    assert_eq!(s.robots.initial_velocity, [2.0, -0.5]);
    assert_eq!(
        s.robots.placement,
        Placement::Random {
            region: [1.0, 1.0, 20.0, 20.0],
            min_separation: 0.5
        }
    );

    assert_eq!(s.fluid.kernel, KernelKind::Wendland);
    assert_eq!(s.fluid.compressibility, Compressibility::Liquid);
    assert_eq!(s.fluid.flow, FlowMode::Both);
    assert_eq!(s.fluid.communication_radius, 3.2);
    assert_eq!(s.fluid.damping, f64::INFINITY, "D = inf is allowed");
    assert_eq!(s.fluid.viscosity, 0.1);

    assert_eq!(s.guidance.mode, GuidanceMode::Route);
    assert_eq!(
        s.guidance(),
        Guidance::Route {
            waypoints: vec![[16.0, 16.0], [39.0, 7.0], [49.0, 17.0]],
            force_magnitude: 5.0
        }
    );

    assert_eq!(s.radio.loss, 0.1);
    assert_eq!(s.radio.loss_model, LossModel::Distance);
    assert_eq!(s.radio.latency_ticks, 2);
    assert_eq!(s.radio.noise_std, 0.05);
    assert_eq!(s.sensing.rays, 72);

    assert_eq!(s.robot_params(7), s.fluid);
    assert_eq!(s.spawn_positions().len(), 50);
}

#[test]
fn defaults_are_filled() {
    let s = minimal(&[]).unwrap();
    assert_eq!(s.name, "");
    assert_eq!(s.description, None);
    assert_eq!(s.dt, 0.05);
    assert_eq!(s.seed, 1);
    assert_eq!(s.clock, ClockMode::Lockstep);
    assert_eq!(s.metrics_every, 0.5);
    assert_eq!(s.lockstep_timeout_ms, 2000);
    assert_eq!(s.join_timeout_s, 30.0);
    assert_eq!(s.join_cap_s, Some(600.0), "filled in on load");
    assert_eq!(s.world.max_inclination_deg, 50.0);
    assert!(s.world.walls);
    assert!(s.world.obstacles.is_empty());
    assert!(s.world.terrain.is_none());
    assert_eq!(s.robots.count, 20);
    assert_eq!(s.robots.initial_velocity, [0.0, 0.0]);
    assert_eq!(
        s.robots.placement,
        Placement::Block {
            center: [10.0, 10.0],
            spacing: 0.5
        },
        "no placement: a block at the centre of the bounds"
    );
    assert_eq!(
        s.fluid,
        FluidParams {
            dt: 0.05,
            ..FluidParams::default()
        }
    );
    assert_eq!(s.guidance, GuidanceSpec::default());
    assert_eq!(s.guidance.force_magnitude, 6.0);
    assert_eq!(s.guidance.force_reduction, 1.0);
    assert_eq!(s.guidance(), Guidance::None);
    assert_eq!(s.radio, RadioSpec::default());
    assert_eq!(s.radio.loss_model, LossModel::Constant);
    assert_eq!(s.sensing.rays, 36);

    let s = Scenario::from_toml_str(
        "duration = 1\n[world]\nbounds = [0, 0, 20, 20]\n[robots.placement]\nkind = \"block\"\n",
        Path::new("."),
        "t.toml",
        &[],
    )
    .unwrap();
    assert_eq!(
        s.robots.placement,
        Placement::Block {
            center: [10.0, 10.0],
            spacing: 0.5
        },
        "block without center: centre of the bounds"
    );
}

#[test]
fn name_and_description_are_allowed() {
    let s = Scenario::from_toml_str(
        &format!("name = \"x\"\ndescription = \"y\"\n{MINIMAL}"),
        Path::new("."),
        "t.toml",
        &[],
    )
    .unwrap();
    assert_eq!(
        (s.name.as_str(), s.description.as_deref()),
        ("x", Some("y"))
    );
}

#[test]
fn overrides_reach_nested_keys_and_enums() {
    let s = minimal(&[
        "fluid.gas_constant=0.5",
        "fluid.compressibility=liquid",   // bare string fallback
        "fluid.kernel=\"cubic_spline\"", // quoted TOML string
        "robots.count=9",
        "radio.loss=0.25",
        "duration=3",
        "clock=realtime",
        "world.walls=false",
        "guidance.mode=target",
        "guidance.target=[5, 6]",
        "robots.placement={ kind = \"list\", points = [[1,1],[2,2],[3,3],[4,4],[5,5],[6,6],[7,7],[8,8],[9,9]] }",
    ])
    .unwrap();
    assert_eq!(s.fluid.gas_constant, 0.5);
    assert_eq!(s.fluid.compressibility, Compressibility::Liquid);
    assert_eq!(s.fluid.kernel, KernelKind::CubicSpline);
    assert_eq!(s.robots.count, 9);
    assert_eq!(s.radio.loss, 0.25);
    assert_eq!(s.duration, 3.0);
    assert_eq!(s.clock, ClockMode::Realtime);
    assert!(!s.world.walls);
    assert_eq!(
        s.guidance(),
        Guidance::Target {
            point: [5.0, 6.0],
            force_magnitude: 6.0
        }
    );
    assert_eq!(s.spawn_positions()[8], [9.0, 9.0]);

    // Later overrides win.
    let s = minimal(&["dt=0.1", "dt=0.2"]).unwrap();
    assert_eq!((s.dt, s.fluid.dt), (0.2, 0.2));

    // Overriding the terrain image of the full example.
    let tmp = full_dir("override-image");
    let dir = tmp.path();
    std::fs::copy(dir.join("hills.png"), dir.join("other.png")).unwrap();
    let s = Scenario::load(
        &dir.join("full.toml"),
        &["world.terrain.image=other.png".into()],
    )
    .unwrap();
    assert_eq!(s.world.terrain.unwrap().image, dir.join("other.png"));
}

#[test]
fn override_errors_name_the_key() {
    let e = minimal(&["fluid.gas_constnt=1"]).unwrap_err().to_string();
    assert!(
        e.contains("fluid.gas_constnt") && e.contains("--set"),
        "{e}"
    );
    let e = minimal(&["radio.los=0.1"]).unwrap_err().to_string();
    assert!(e.contains("radio.los"), "{e}");
    let e = minimal(&["duration.x=1"]).unwrap_err().to_string();
    assert!(e.contains("duration.x") && e.contains("`duration`"), "{e}");
    let e = minimal(&["fluid.gas_constant"]).unwrap_err().to_string();
    assert!(e.contains("fluid.gas_constant") && e.contains('='), "{e}");
    let e = minimal(&["fluid.dt=0.1"]).unwrap_err().to_string();
    assert!(
        e.contains("fluid.dt") && e.contains("top-level `dt`"),
        "{e}"
    );
    let e = minimal(&["radio.loss=2"]).unwrap_err().to_string();
    assert!(
        e.contains("radio.loss") && e.contains("--set radio.loss=2"),
        "{e}"
    );
    let e = minimal(&["fluid.compressibility=plasma"])
        .unwrap_err()
        .to_string();
    assert!(e.contains("plasma") && e.contains("liquid"), "{e}");
}

#[test]
fn round_trip_through_to_toml_string() {
    let tmp = full_dir("roundtrip");
    let dir = tmp.path();
    let s = Scenario::load(&dir.join("full.toml"), &[]).unwrap();
    let text = s.to_toml_string();
    let table: toml::Table = text.parse().unwrap();
    assert!(
        !table["fluid"].as_table().unwrap().contains_key("dt"),
        "{text}"
    );
    let back = Scenario::from_toml_str(&text, &s.base_dir, "resolved.toml", &[])
        .unwrap_or_else(|e| panic!("{e}\n{text}"));
    assert_eq!(back, s, "{text}");
    // Loaded from elsewhere too: the terrain path is absolute.
    let elsewhere = Scenario::from_toml_str(&text, Path::new("/"), "r.toml", &[]).unwrap();
    assert_eq!(elsewhere.world, s.world);

    let m = minimal(&["guidance.mode=direct", "guidance.force=[1, 2]"]).unwrap();
    let text = m.to_toml_string();
    let back = Scenario::from_toml_str(&text, &m.base_dir, "r.toml", &[]).unwrap();
    assert_eq!(back, m, "{text}");
    // Every default is written.
    for key in [
        "seed = 1",
        "rays = 36",
        "gas_constant = 5.0",
        "max_inclination_deg",
    ] {
        assert!(text.contains(key), "{key} missing in\n{text}");
    }
}

#[test]
fn misspelt_key_is_refused_naming_it_with_line() {
    let text = "duration = 10\n[world]\nbounds = [0, 0, 20, 20]\n[fluid]\ngas_constnt = 5\n";
    let e = err_of(text, &[]);
    assert!(e.contains("fluid.gas_constnt"), "{e}");
    assert!(e.contains("t.toml:5"), "{e}");
    assert!(
        e.contains("gas_constant"),
        "serde lists the allowed keys: {e}"
    );

    let e = err_of(&format!("durration = 3\n{MINIMAL}"), &[]);
    assert!(e.contains("durration") && e.contains("t.toml:1"), "{e}");

    let e = err_of(&format!("{MINIMAL}[radio]\nlatency = 3\n"), &[]);
    assert!(e.contains("radio.latency"), "{e}");

    let e = err_of(
        &format!("{MINIMAL}[[world.obstacles]]\nshape = \"circle\"\ncenter = [1, 1]\nradius = 1\nradus = 2\n"),
        &[],
    );
    assert!(e.contains("radus"), "{e}");
}

#[test]
fn unknown_enum_value_lists_the_allowed_ones() {
    let e = err_of(
        &format!("{MINIMAL}[fluid]\ncompressibility = \"plasma\"\n"),
        &[],
    );
    assert!(
        e.contains("fluid.compressibility") && e.contains("plasma"),
        "{e}"
    );
    assert!(e.contains("gas") && e.contains("liquid_linear"), "{e}");
    let e = err_of(&format!("clock = \"fast\"\n{MINIMAL}"), &[]);
    assert!(
        e.contains("clock") && e.contains("lockstep") && e.contains("realtime"),
        "{e}"
    );
    let e = err_of(
        &format!("{MINIMAL}[[world.obstacles]]\nshape = \"blob\"\n"),
        &[],
    );
    assert!(e.contains("blob") && e.contains("circle"), "{e}");
}

#[test]
fn nan_and_inf_are_refused_naming_the_key() {
    for (text, key) in [
        (
            format!("{MINIMAL}[fluid]\ngas_constant = nan\n"),
            "fluid.gas_constant",
        ),
        (
            format!("{MINIMAL}[radio]\nnoise_std = nan\n"),
            "radio.noise_std",
        ),
        (format!("{MINIMAL}[radio]\nloss = inf\n"), "radio.loss"),
        (
            format!("{MINIMAL}[robots]\ninitial_velocity = [nan, 0]\n"),
            "robots.initial_velocity",
        ),
        (
            format!("{MINIMAL}[guidance]\nforce_magnitude = -inf\n"),
            "guidance.force_magnitude",
        ),
        (
            "duration = inf\n[world]\nbounds = [0, 0, 20, 20]\n".to_string(),
            "duration",
        ),
        (
            "duration = 1\n[world]\nbounds = [0, 0, nan, 20]\n".to_string(),
            "world.bounds",
        ),
        (
            format!("{MINIMAL}[fluid]\ndamping = -inf\n"),
            "fluid.damping",
        ),
        (
            format!("{MINIMAL}[fluid]\ndamping = nan\n"),
            "fluid.damping",
        ),
    ] {
        let e = err_of(&text, &[]);
        assert!(e.contains(&format!("`{key}`")), "{key}: {e}");
    }
    let e = minimal(&["fluid.kappa=nan"]).unwrap_err().to_string();
    assert!(e.contains("fluid.kappa"), "{e}");
    minimal(&["fluid.damping=inf"]).expect("D = inf is Table 6's setting");
}

#[test]
fn values_past_their_physical_range_are_refused_naming_the_key_and_the_range() {
    for (set, key, range) in [
        ("fluid.max_speed=1e308", "fluid.max_speed", "(0, 100] m/s"),
        ("fluid.gamma=1e308", "fluid.gamma", "(0, 20]"),
        ("fluid.mass=1e-308", "fluid.mass", "[0.001, 1000]"),
        (
            "fluid.rest_density=1e-308",
            "fluid.rest_density",
            "[0.001, 1000]",
        ),
        (
            "fluid.sensing_radius=1e308",
            "fluid.sensing_radius",
            "(0, 100] m",
        ),
        (
            "guidance.force_magnitude=1e308",
            "guidance.force_magnitude",
            "[0, 1000] m/s²",
        ),
    ] {
        let e = minimal(&[set]).unwrap_err();
        assert_eq!(e.key(), Some(key), "{set}: {e}");
        assert!(e.to_string().contains(range), "{set}: {e}");
    }
    // Positive controls: the upper ends themselves.
    minimal(&[
        "fluid.max_speed=100",
        "fluid.mass=0.001",
        "fluid.rest_density=0.001",
        "guidance.force_magnitude=1000",
    ])
    .expect("the ends of the ranges");
    minimal(&["fluid.rest_density=0.5"]).expect("fig20-incompressible-corridor's ρ0");
}

#[test]
fn world_bounds_past_a_million_metres_are_refused_naming_the_key() {
    for set in [
        "world.bounds=[-1e300, -1e300, 1e300, 1e300]",
        "world.bounds=[0.0, 0.0, 1.7976931348623157e308, 10.0]",
        "world.bounds=[-1000000.5, 0.0, 10.0, 10.0]",
        "world.bounds=[0.0, 0.0, 10.0, 1e7]",
    ] {
        let e = minimal(&[set]).unwrap_err();
        assert_eq!(e.key(), Some("world.bounds"), "{set}: {e}");
        assert!(e.to_string().contains("1000000 m"), "{set}: {e}");
    }
    // Not a number, inverted, empty: refused as before, by the same key.
    for set in [
        "world.bounds=[nan, 0.0, 10.0, 10.0]",
        "world.bounds=[10.0, 0.0, 0.0, 10.0]",
        "world.bounds=[0.0, 5.0, 10.0, 5.0]",
    ] {
        let e = minimal(&[set]).unwrap_err();
        assert_eq!(e.key(), Some("world.bounds"), "{set}: {e}");
    }
    // Positive controls: the ends of the range (the world's grid caps the area).
    let s = minimal(&["world.bounds=[-1e6, -1e6, 1e6, 1e6]"]).expect("the range's ends");
    assert_eq!(s.world.bounds, Some([-1e6, -1e6, 1e6, 1e6]));
    minimal(&["world.bounds=[-5.0, -5.0, 5.0, 5.0]"]).expect("a small world");

    // A terrain's extent counts as the bounds: 100 px of 10 km reach 1000 km.
    let tmp = full_dir("huge-pixels");
    let dir = tmp.path();
    let text = std::fs::read_to_string(dir.join("full.toml")).unwrap();
    let far = ["world.terrain.metres_per_pixel=20000.0"];
    let e = Scenario::from_toml_str(&text, dir, "full.toml", &ov(&far)).unwrap_err();
    assert_eq!(e.key(), Some("world.bounds"), "{e}");
    let near = ["world.terrain.metres_per_pixel=10000.0"];
    let e = Scenario::from_toml_str(&text, dir, "full.toml", &ov(&near)).err();
    assert!(
        e.as_ref().is_none_or(|e| e.key() != Some("world.bounds")),
        "100 px of 10 km are within the range: {e:?}"
    );
}

fn ov(sets: &[&str]) -> Vec<String> {
    sets.iter().map(|s| s.to_string()).collect()
}

#[test]
fn rd_above_rc_is_refused_naming_both() {
    let text = format!("{MINIMAL}[fluid]\ncommunication_radius = 1.0\ndeployment_radius = 1.6\n");
    let e = err_of(&text, &[]);
    assert!(
        e.contains("fluid.deployment_radius") && e.contains("fluid.communication_radius"),
        "{e}"
    );
    let e = minimal(&["fluid.deployment_radius=3"]).unwrap_err();
    assert_eq!(e.key(), Some("fluid.deployment_radius"));
}

#[test]
fn fluid_dt_in_the_file_is_refused() {
    let e = err_of(&format!("{MINIMAL}[fluid]\ndt = 0.1\n"), &[]);
    assert!(
        e.contains("fluid.dt") && e.contains("top-level `dt`") && e.contains("t.toml:5"),
        "{e}"
    );
}

#[test]
fn missing_terrain_file_is_refused_naming_the_path() {
    let tmp = full_dir("missing-terrain");
    let dir = tmp.path();
    std::fs::remove_file(dir.join("hills.png")).unwrap();
    let e = Scenario::load(&dir.join("full.toml"), &[]).unwrap_err();
    assert!(matches!(e, ScenarioError::Terrain { .. }), "{e:?}");
    let msg = e.to_string();
    assert!(
        msg.contains(&dir.join("hills.png").display().to_string()),
        "{msg}"
    );
    assert!(msg.contains("world.terrain.image"), "{msg}");

    // With bounds given, the image is still required.
    let text = format!("{MINIMAL}[world.terrain]\nimage = \"nope.png\"\n");
    let e = err_of(&text, &[]);
    assert!(
        e.contains("/nonexistent/nope.png") && e.contains("does not exist"),
        "{e}"
    );
    // Not an image.
    std::fs::write(dir.join("hills.png"), b"not a png").unwrap();
    let e = Scenario::load(&dir.join("full.toml"), &[])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("hills.png") && e.contains("not a readable image"),
        "{e}"
    );
}

#[test]
fn block_placement_of_20_at_half_a_metre() {
    let s = minimal(&[
        "robots.placement={ kind = \"block\", center = [10, 10] }",
        "robots.count=20",
    ])
    .unwrap();
    let p = s.spawn_positions();
    assert_eq!(p.len(), 20);
    let mut distinct = p.clone();
    distinct.sort_by(|a, b| a.partial_cmp(b).unwrap());
    distinct.dedup();
    assert_eq!(distinct.len(), 20, "all distinct");
    let (cx, cy) = p.iter().fold((0.0, 0.0), |(x, y), q| (x + q[0], y + q[1]));
    assert!(
        (cx / 20.0 - 10.0).abs() < 1e-12 && (cy / 20.0 - 10.0).abs() < 1e-12,
        "centred"
    );
    for (i, a) in p.iter().enumerate() {
        let nn = p
            .iter()
            .enumerate()
            .filter(|&(j, _)| j != i)
            .map(|(_, b)| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt())
            .fold(f64::INFINITY, f64::min);
        assert!(
            (nn - 0.5).abs() < 1e-12,
            "robot {i}: nearest neighbour at {nn}"
        );
    }
    // Row-major from the lower-left, ⌈√20⌉ = 5 columns.
    assert_eq!(p[0], [9.0, 9.25]);
    assert_eq!(p[4], [11.0, 9.25]);
    assert_eq!(p[5], [9.0, 9.75]);
}

#[test]
fn random_placement_is_deterministic_and_separated() {
    let set = |seed: u64| {
        minimal(&[
            "robots.count=200",
            "robots.placement={ kind = \"random\", region = [0, 0, 20, 20], min_separation = 0.8 }",
            &format!("seed={seed}"),
        ])
        .unwrap()
    };
    let a = set(5).spawn_positions();
    assert_eq!(a, set(5).spawn_positions(), "same seed, same positions");
    assert_ne!(a, set(6).spawn_positions(), "another seed, other positions");
    assert_eq!(a.len(), 200);
    for (i, p) in a.iter().enumerate() {
        assert!(p[0] >= 0.0 && p[0] <= 20.0 && p[1] >= 0.0 && p[1] <= 20.0);
        for q in &a[i + 1..] {
            let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
            assert!(d >= 0.8, "{p:?} and {q:?} {d} apart");
        }
    }
    // Infeasible density is a validation error, not a hang or a panic.
    let e = minimal(&[
        "robots.count=1000",
        "robots.placement={ kind = \"random\", region = [0, 0, 2, 2], min_separation = 0.5 }",
    ])
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("robots.placement") && e.contains("of 1000"),
        "{e}"
    );
}

#[test]
fn placement_problems_are_refused() {
    let e = minimal(&[
        "robots.count=3",
        "robots.placement={ kind = \"list\", points = [[1, 1]] }",
    ])
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("robots.placement.points") && e.contains("robots.count is 3"),
        "{e}"
    );
    let e = minimal(&[
        "robots.count=2",
        "robots.placement={ kind = \"list\", points = [[1, 1], [1, 1]] }",
    ])
    .unwrap_err()
    .to_string();
    assert!(e.contains("both start"), "{e}");
    let e = minimal(&["robots.placement={ kind = \"block\", center = [30, 30] }"])
        .unwrap_err()
        .to_string();
    assert!(e.contains("outside world.bounds"), "{e}");
    let e = err_of(
        &format!(
            "{MINIMAL}[[world.obstacles]]\nshape = \"circle\"\ncenter = [10, 10]\nradius = 3\n"
        ),
        &[],
    );
    assert!(e.contains("inside world.obstacles[0]"), "{e}");
    let e = minimal(&["robots.count=0"]).unwrap_err().to_string();
    assert!(e.contains("robots.count"), "{e}");
    let e = minimal(&["robots.count=1000001"]).unwrap_err().to_string();
    assert!(e.contains("robots.count") && e.contains("1000000"), "{e}");
}

#[test]
fn a_scenario_holds_more_robots_than_a_bus_run_starts() {
    // Above the bus's cap (one process per robot) up to the in-process one: loaded.
    let n = crate::MAX_BUS_ROBOTS + 1;
    let s = minimal(&[
        format!("robots.count={n}").as_str(),
        "robots.placement={ kind = \"block\", center = [50.0, 50.0], spacing = 0.4 }",
        "world.bounds=[0.0, 0.0, 100.0, 100.0]",
    ])
    .expect("a scenario over the bus cap loads");
    assert_eq!(s.robots.count, n);
    assert_eq!(s.spawn_positions().len(), n as usize);
    let e = minimal(&[format!("robots.count={}", crate::MAX_ROBOTS + 1).as_str()])
        .unwrap_err()
        .to_string();
    assert!(e.contains("robots.count"), "{e}");
}

#[test]
fn guidance_is_checked() {
    let e = minimal(&["guidance.mode=route"]).unwrap_err().to_string();
    assert!(e.contains("guidance.waypoints"), "{e}");
    let e = minimal(&["guidance.mode=target"]).unwrap_err().to_string();
    assert!(e.contains("guidance.target"), "{e}");
    let e = minimal(&["guidance.mode=direct", "guidance.force_reduction=1.5"])
        .unwrap_err()
        .to_string();
    assert!(e.contains("guidance.force_reduction"), "{e}");
    let e = minimal(&["guidance.mode=teleport"])
        .unwrap_err()
        .to_string();
    assert!(e.contains("teleport") && e.contains("route"), "{e}");
    let s = minimal(&[
        "guidance.mode=direct",
        "guidance.force=[10, -2]",
        "guidance.force_reduction=0.94",
    ])
    .unwrap();
    assert_eq!(
        s.guidance(),
        Guidance::Direct {
            force: [10.0, -2.0],
            reduction: 0.94
        }
    );
}

#[test]
fn ranges_are_checked() {
    for (ov, key) in [
        ("duration=0", "duration"),
        ("dt=-1", "dt"),
        ("dt=100", "dt"),
        ("metrics_every=0", "metrics_every"),
        ("lockstep_timeout_ms=0", "lockstep_timeout_ms"),
        ("join_timeout_s=0", "join_timeout_s"),
        ("join_timeout_s=3601", "join_timeout_s"),
        ("join_cap_s=3601", "join_cap_s"),
        ("join_cap_s=29", "join_cap_s"),
        ("join_cap_s=nan", "join_cap_s"),
        ("world.max_inclination_deg=0", "world.max_inclination_deg"),
        ("world.max_inclination_deg=91", "world.max_inclination_deg"),
        ("world.bounds=[5, 0, 1, 20]", "world.bounds"),
        ("radio.latency_ticks=101", "radio.latency_ticks"),
        ("radio.loss=-0.1", "radio.loss"),
        ("radio.noise_std=-1", "radio.noise_std"),
        ("sensing.rays=3", "sensing.rays"),
        ("sensing.rays=721", "sensing.rays"),
        ("robots.count=-1", "robots.count"),
        ("fluid.kappa=0", "fluid.kappa"),
        ("fluid.max_nodal_spacing=2", "fluid.max_nodal_spacing"),
        ("fluid.approach_bias=5", "fluid.approach_bias"),
        (
            "world.obstacles=[{ shape = \"polygon\", points = [[0,0],[1,1]] }]",
            "world.obstacles[0].points",
        ),
        (
            "world.obstacles=[{ shape = \"circle\", center = [0,0], radius = 0 }]",
            "world.obstacles[0].radius",
        ),
        (
            "world.obstacles=[{ shape = \"segment\", from = [1,1], to = [1,1] }]",
            "world.obstacles[0].to",
        ),
    ] {
        let e = minimal(&[ov]).expect_err(ov);
        assert_eq!(e.key(), Some(key), "{ov}: {e}");
    }
    let e = err_of("[world]\nbounds = [0, 0, 1, 1]\n", &[]);
    assert!(e.contains("duration"), "{e}");
    let e = err_of("duration = 1\n", &[]);
    assert!(e.contains("world.bounds") && e.contains("required"), "{e}");
}

#[test]
fn malformed_toml_gives_line_and_column() {
    let e = Scenario::from_toml_str("duration = 10\n[world\n", Path::new("."), "bad.toml", &[])
        .unwrap_err();
    assert!(matches!(e, ScenarioError::Syntax { .. }), "{e:?}");
    let msg = e.to_string();
    assert!(msg.starts_with("bad.toml:2:"), "{msg}");
    let e = err_of("duration = \"ten\"\n[world]\nbounds = [0,0,1,1]\n", &[]);
    assert!(e.contains("duration") && e.contains("t.toml:1"), "{e}");
}

#[test]
fn load_reports_unreadable_file() {
    let e = Scenario::load(Path::new("/nonexistent/x.toml"), &[]).unwrap_err();
    assert!(matches!(e, ScenarioError::Io { .. }));
    assert!(e.to_string().contains("/nonexistent/x.toml"));
}

mod fuzz {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

        #[test]
        fn no_string_makes_from_toml_str_panic(text in "\\PC{0,200}") {
            let _ = Scenario::from_toml_str(&text, Path::new("/nonexistent"), "f.toml", &[]);
        }

        #[test]
        fn no_toml_like_text_makes_it_panic(
            lines in proptest::collection::vec(
                prop_oneof![
                    Just("duration = 1".to_string()),
                    Just("[world]".to_string()),
                    Just("bounds = [0, 0, 10, 10]".to_string()),
                    Just("[robots]".to_string()),
                    Just("[fluid]".to_string()),
                    Just("[[world.obstacles]]".to_string()),
                    Just("placement = { kind = \"random\", region = [0, 0, 1, 1] }".to_string()),
                    "[a-z_.]{1,12} = (-?[0-9]{1,4}(\\.[0-9])?|nan|inf|\"[a-z]{0,6}\"|\\[[0-9, ]{0,8}\\]|true)",
                ],
                0..12,
            ),
            ov in proptest::collection::vec("[a-z_.]{1,16}=[a-z0-9\\[\\], .\"]{0,10}", 0..3),
        ) {
            let text = lines.join("\n");
            let _ = Scenario::from_toml_str(&text, Path::new("/nonexistent"), "f.toml", &ov);
        }
    }
}

#[test]
fn body_models_per_scenario_and_per_robot() {
    let s = minimal(&[]).unwrap();
    assert_eq!(s.body_of(0), None, "point by default");
    let text = format!(
        "{MINIMAL}[robots]\ncount = 4\nmodel = \"unicycle\"\n\
         [robots.unicycle]\nmax_speed = 0.22\nlookahead = 0.05\n\
         [[robots.bodies]]\nids = [2]\nmodel = \"point\"\n"
    );
    let s = Scenario::from_toml_str(&text, Path::new("/nonexistent"), "u.toml", &[]).unwrap();
    let u = s.body_of(0).expect("unicycle");
    assert_eq!(u.max_speed, 0.22);
    assert_eq!(u.lookahead, 0.05);
    assert_eq!(u.max_turn_rate, Unicycle::default().max_turn_rate);
    assert_eq!(s.body_of(2), None, "robot 2 is a point");
    assert!(s.body_of(3).is_some());
    // The resolved file keeps it, and a point scenario writes none of the new keys.
    let again = Scenario::from_toml_str(
        &s.to_toml_string(),
        Path::new("/nonexistent"),
        "u.toml",
        &[],
    )
    .unwrap();
    assert_eq!(again.robots, s.robots);
    let plain = minimal(&[]).unwrap().to_toml_string();
    assert!(
        !plain.contains("unicycle") && !plain.contains("range_noise"),
        "{plain}"
    );
    // Start heading: explicit, else along the entry velocity, else 0.
    assert_eq!(
        minimal(&["robots.heading=1.5"]).unwrap().start_heading(),
        1.5
    );
    let v = minimal(&["robots.initial_velocity=[0.0, -2.0]"]).unwrap();
    assert_eq!(v.start_heading(), -std::f64::consts::FRAC_PI_2);
    assert_eq!(minimal(&[]).unwrap().start_heading(), 0.0);
}

#[test]
fn bad_body_and_scan_values_are_refused_naming_key_and_range() {
    let e = minimal(&["robots.unicycle.lookahead=0"])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("robots.unicycle") && e.contains("lookahead"),
        "{e}"
    );
    let e = minimal(&["robots.unicycle.max_turn_rate=1e308"])
        .unwrap_err()
        .to_string();
    assert!(e.contains("max_turn_rate") && e.contains("(0, 100]"), "{e}");
    assert!(minimal(&["robots.model=\"tank\""]).is_err());
    let e = minimal(&["sensing.model=\"scan\"", "sensing.range_noise=2"])
        .unwrap_err()
        .to_string();
    assert!(e.contains("sensing.range_noise"), "{e}");
    let e = minimal(&["sensing.range_noise=0.1"])
        .unwrap_err()
        .to_string();
    assert!(e.contains("scan"), "noise on the exact fan: {e}");
    let e = minimal(&["sensing.model=\"scan\"", "sensing.max_range=0"])
        .unwrap_err()
        .to_string();
    assert!(e.contains("sensing.max_range"), "{e}");
    // The same keys at their bounds are taken.
    assert!(minimal(&[
        "robots.model=\"unicycle\"",
        "robots.unicycle.max_turn_rate=100",
        "robots.unicycle.radius=0",
        "sensing.model=\"scan\"",
        "sensing.range_noise=1",
        "sensing.max_range=1000",
    ])
    .is_ok());
}

#[test]
fn the_join_wait_is_a_stall_bound_under_a_cap() {
    // An old file's `join_timeout_s` (once the whole wait) still loads: the cap is at
    // least as long, so no run that started before waits less now.
    for (sets, stall, cap) in [
        (&[][..], 30.0, 600.0),
        (&["join_timeout_s=2"][..], 2.0, 600.0),
        (&["join_timeout_s=900"][..], 900.0, 900.0),
        (&["join_timeout_s=3600"][..], 3600.0, 3600.0),
        (&["join_cap_s=30"][..], 30.0, 30.0),
        (&["join_timeout_s=5", "join_cap_s=3600"][..], 5.0, 3600.0),
    ] {
        let s = minimal(sets).unwrap_or_else(|e| panic!("{sets:?}: {e}"));
        assert_eq!((s.join_timeout_s, s.join_cap_s()), (stall, cap), "{sets:?}");
        // The resolved file names the cap, and loads back to the same scenario.
        let text = s.to_toml_string();
        assert!(text.contains(&format!("join_cap_s = {cap:?}")), "{text}");
        let back = Scenario::from_toml_str(&text, Path::new("/nonexistent"), "back", &[])
            .expect("loads back");
        assert_eq!(back, s);
    }
    // Refusals name the key and the range they missed.
    let e = minimal(&["join_cap_s=10"]).expect_err("below the stall bound");
    assert!(e.to_string().contains("[30, 3600]"), "{e}");
    let e = minimal(&["join_timeout_s=7200"]).expect_err("beyond an hour");
    assert!(
        e.to_string().contains("join_timeout_s") && e.to_string().contains("3600"),
        "{e}"
    );
    let e = minimal(&["join_timeout_s=900", "join_cap_s=600"]).expect_err("cap < stall");
    assert_eq!(e.key(), Some("join_cap_s"), "{e}");
}

#[test]
fn exits_load_round_trip_and_are_refused_outside_their_range() {
    // MINIMAL's world is [0, 0, 20, 20], its one robot starts at the default block centre.
    let with = |region: &str| format!("{MINIMAL}[[world.exits]]\nregion = {region}\n");
    let ok = |text: &str| {
        Scenario::from_toml_str(text, Path::new("/nonexistent"), "t.toml", &[])
            .unwrap_or_else(|e| panic!("{e}\n{text}"))
    };
    // Positive controls: a corner exit, one reaching past the bounds, one along an edge.
    for region in [
        "[18.0, 18.0, 20.0, 20.0]",
        "[19.0, -5.0, 25.0, 25.0]",
        "[0.0, 19.5, 20.0, 20.0]",
    ] {
        let s = ok(&with(region));
        assert_eq!(s.world.exits.len(), 1, "{region}");
        let back = ok(&s.to_toml_string());
        assert_eq!(back, s, "round trip of {region}");
    }
    let s = ok(&with("[18.0, 18.0, 20.0, 20.0]"));
    assert!(s.world.exits[0].contains([18.0, 20.0]), "edges are inside");
    assert!(!s.world.exits[0].contains([17.99, 19.0]));
    // No exit: nothing written, so every committed scenario's resolved file is unchanged.
    assert!(!minimal(&[]).unwrap().to_toml_string().contains("exits"));

    for (region, says) in [
        ("[20.0, 18.0, 18.0, 20.0]", "xmin < xmax"),
        ("[18.0, 18.0, 20.0, 18.0]", "ymin < ymax"),
        ("[18.0, nan, 20.0, 20.0]", "xmin < xmax"),
        ("[18.0, 18.0, inf, 20.0]", "xmin < xmax"),
        ("[18.0, 18.0, 2e6, 20.0]", "MAX_COORDINATE"),
        ("[21.0, 0.0, 30.0, 20.0]", "does not overlap"),
        // Touching the edge is no area to enter.
        ("[20.0, 0.0, 30.0, 20.0]", "does not overlap"),
    ] {
        let e = Scenario::from_toml_str(&with(region), Path::new("/nonexistent"), "t.toml", &[])
            .expect_err(region);
        assert_eq!(e.key(), Some("world.exits[0].region"), "{region}: {e}");
        assert!(e.to_string().contains(says), "{region}: {e}");
    }
    let e = err_of(
        &format!("{MINIMAL}[[world.exits]]\nregion = [18.0, 18.0, 20.0, 20.0]\nsize = 2\n"),
        &[],
    );
    assert!(e.contains("size"), "a misspelt key: {e}");
    let many: String = (0..=MAX_EXITS)
        .map(|_| "[[world.exits]]\nregion = [18.0, 18.0, 20.0, 20.0]\n")
        .collect();
    let e = err_of(&format!("{MINIMAL}{many}"), &[]);
    assert!(e.contains("at most 64 exits"), "{e}");
    let ok_many: String = (0..MAX_EXITS)
        .map(|_| "[[world.exits]]\nregion = [18.0, 18.0, 20.0, 20.0]\n")
        .collect();
    assert_eq!(
        ok(&format!("{MINIMAL}{ok_many}")).world.exits.len(),
        MAX_EXITS
    );
}

#[test]
fn a_robot_or_an_entrance_inside_an_exit_is_refused() {
    let start = "duration = 10\n[world]\nbounds = [0, 0, 20, 20]\n\
                 [robots]\ncount = 1\nplacement = { kind = \"list\", points = [[2.0, 2.0]] }\n";
    let deploy = "[ccl.deployment]\nmode = \"adaptive\"\nentrances = [[5.0, 5.0]]\n";
    let exit = |r: &str| format!("[[world.exits]]\nregion = {r}\n");
    let load =
        |text: String| Scenario::from_toml_str(&text, Path::new("/nonexistent"), "t.toml", &[]);
    // Control: the exit away from both.
    assert!(load(format!(
        "{start}{}{deploy}",
        exit("[15.0, 15.0, 20.0, 20.0]")
    ))
    .is_ok());
    let e = load(format!("{start}{}{deploy}", exit("[1.0, 1.0, 3.0, 3.0]"))).unwrap_err();
    assert_eq!(e.key(), Some("robots.placement"), "{e}");
    assert!(e.to_string().contains("world.exits[0]"), "{e}");
    let e = load(format!("{start}{}{deploy}", exit("[4.0, 4.0, 6.0, 6.0]"))).unwrap_err();
    assert_eq!(e.key(), Some("ccl.deployment.entrances[0]"), "{e}");
    assert!(e.to_string().contains("world.exits[0]"), "{e}");
}
