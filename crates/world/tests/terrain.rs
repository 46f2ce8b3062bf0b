//! Height-map terrain: slope obstacles, orientation, loading errors.

mod common;

use common::{scenario_in, temp_dir, write_gray};
use fluidswarm_world::{Sim, Terrain, WorldError};

/// 30×6 px: flat, a gentle ramp (~17°), flat, a steep ramp (~78°), flat.
fn ramps() -> Vec<u8> {
    let col = |c: i32| -> u8 {
        match c {
            ..=10 => 0,
            11..=15 => (4 * (c - 10)) as u8,
            16..=20 => 20,
            21..=23 => (20 + 60 * (c - 20)) as u8,
            _ => 200,
        }
    };
    (0..6).flat_map(|_| (0..30).map(col)).collect()
}

#[test]
fn steep_ramp_is_an_obstacle_gentle_ramp_is_not() {
    let t = Terrain::from_gray(30, 6, &ramps(), 0.1, 2.0).expect("terrain");
    let obs = t.slope_obstacles(45.0);
    for j in 0..6 {
        for i in 0..30 {
            // Central differences: the steep step spans columns 20..=23.
            let expected = (20..=23).contains(&i);
            assert_eq!(obs[j * 30 + i], expected, "cell ({i}, {j})");
        }
    }
    // A lower threshold catches the gentle ramp too (≈17° inside, ≈9° at its ends).
    let obs = t.slope_obstacles(5.0);
    assert!((10..=15).all(|i| obs[2 * 30 + i]));
    assert!(!obs[2 * 30 + 5] && !obs[2 * 30 + 18]);
    // The threshold is strict and in degrees: 90° blocks nothing.
    assert!(t.slope_obstacles(90.0).iter().all(|b| !b));
}

#[test]
fn rows_are_flipped_so_plus_y_is_up() {
    // 2×3 image, top row white.
    let gray = [255, 255, 0, 0, 0, 0];
    let t = Terrain::from_gray(2, 3, &gray, 0.5, 3.0).expect("terrain");
    assert_eq!(
        t.height_at([0.2, 1.3]),
        3.0,
        "top of the world = top of the image"
    );
    assert_eq!(t.height_at([0.2, 0.2]), 0.0);
    assert_eq!(t.height_at([5.0, 5.0]), 0.0, "outside the terrain");
}

#[test]
fn png_and_bmp_load_and_feed_the_sim() {
    let tmp = temp_dir("terrain");
    let dir = tmp.path();
    write_gray(&dir.join("ramps.png"), 30, 6, &ramps());
    write_gray(&dir.join("ramps.bmp"), 30, 6, &ramps());
    let a = Terrain::load(&dir.join("ramps.png"), 0.1, 2.0).expect("png");
    let b = Terrain::load(&dir.join("ramps.bmp"), 0.1, 2.0).expect("bmp");
    assert_eq!(a, b);

    let s = scenario_in(
        "duration = 1.0\n[world]\nmax_inclination_deg = 45.0\n\
         [world.terrain]\nimage = \"ramps.png\"\nmetres_per_pixel = 0.1\nheight_scale = 2.0\n\
         [robots]\ncount = 1\nplacement = { kind = \"list\", points = [[0.55, 0.3]] }\n",
        dir,
    );
    let mut sim = Sim::new(&s).expect("sim");
    assert_eq!(
        sim.occupancy().bounds(),
        [0.0, 0.0, 3.0, 0.6000000000000001]
    );
    assert!(
        matches!(sim.add_robot(9, [2.15, 0.3]), Err(WorldError::Spawn { .. })),
        "on the steep ramp"
    );
    sim.add_robot(1, [1.85, 0.3]).expect("flat ground");
    let f = &sim.frames()[0];
    assert!((f.z - 20.0 / 255.0 * 2.0).abs() < 1e-12);
    // The ramp starts at x = 2.0, 0.15 m east of the robot.
    let east = f
        .obstacles
        .iter()
        .find(|o| o.bearing == 0.0)
        .expect("the ramp is sensed ahead");
    assert!((east.range - 0.15).abs() < 1e-9, "{}", east.range);
}

#[test]
fn missing_or_broken_image_is_named() {
    let tmp = temp_dir("terrain-bad");
    let dir = tmp.path();
    let missing = dir.join("nope.png");
    match Terrain::load(&missing, 0.1, 1.0) {
        Err(WorldError::Terrain { path, .. }) => assert_eq!(path, missing),
        other => panic!("{other:?}"),
    }
    let broken = dir.join("broken.png");
    std::fs::write(&broken, b"not a png at all").expect("write");
    let e = Terrain::load(&broken, 0.1, 1.0).expect_err("undecodable");
    assert!(e.to_string().contains("broken.png"), "{e}");
}
