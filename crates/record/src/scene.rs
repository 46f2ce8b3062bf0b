//! The swarm as Foxglove's 3D panel draws it, built from plain world data (no I/O), so
//! the MCAP recording and a live view show the same scene.
//!
//! Everything is in the `world` frame: x, y as the world's, z the terrain height.
//! Entity ids name what they show (`robot/7`, `rs/7`, `rc/7`, `links`, `obstacle/2`), so
//! the 3D panel lists them and each can be hidden on its own.

use std::collections::BTreeMap;

use fluidswarm_protocol::{EventLevel, TelemetryEvent};
use fluidswarm_world::geometry::Shape;
use fluidswarm_world::terrain::Terrain;
use foxglove::messages::log::Level;
use foxglove::messages::{
    line_primitive, scene_entity_deletion, ArrowPrimitive, Color, CubePrimitive, CylinderPrimitive,
    Grid, LinePrimitive, Log, PackedElementField, Point3, Pose, Quaternion, SceneEntity,
    SceneEntityDeletion, SceneUpdate, SpherePrimitive, Timestamp, Vector2, Vector3,
};

/// The frame every entity is drawn in.
pub const FRAME: &str = "world";

/// One robot's pose as the scene draws it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotPose {
    pub id: u32,
    /// Position [m].
    pub position: [f64; 2],
    /// Ground height under it [m].
    pub z: f64,
    /// Velocity [m/s].
    pub velocity: [f64; 2],
    /// A unicycle body's heading [rad]; `None` for a point.
    pub heading: Option<f64>,
}

/// Sim time [s] as a Foxglove timestamp (sim time, not wall time: t = 0 is the run's
/// start). Negative or non-finite times clamp to 0.
pub fn stamp(t: f64) -> Timestamp {
    let ns = nanos(t);
    Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

/// Sim time [s] in nanoseconds, the log time of a message.
pub fn nanos(t: f64) -> u64 {
    if t.is_finite() && t > 0.0 {
        (t * 1e9).round() as u64
    } else {
        0
    }
}

fn rgba(r: f64, g: f64, b: f64, a: f64) -> Option<Color> {
    Some(Color { r, g, b, a })
}

fn at(x: f64, y: f64, z: f64) -> Option<Pose> {
    Some(Pose {
        position: Some(Vector3 { x, y, z }),
        orientation: Some(Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }),
    })
}

/// Rotation about z by `yaw` [rad].
fn heading(yaw: f64) -> Option<Quaternion> {
    let h = yaw / 2.0;
    Some(Quaternion {
        x: 0.0,
        y: 0.0,
        z: h.sin(),
        w: h.cos(),
    })
}

fn entity(t: f64, id: String) -> SceneEntity {
    SceneEntity {
        timestamp: Some(stamp(t)),
        frame_id: FRAME.to_string(),
        id,
        ..Default::default()
    }
}

fn deletions(t: f64, prefix: &str, gone: &[u32]) -> Vec<SceneEntityDeletion> {
    gone.iter()
        .map(|id| SceneEntityDeletion {
            timestamp: Some(stamp(t)),
            r#type: scene_entity_deletion::Type::MatchingId as i32,
            id: format!("{prefix}/{id}"),
        })
        .collect()
}

/// Robot diameter as drawn [m].
const BODY: f64 = 0.25;
/// Speed below which no velocity arrow is drawn [m/s].
const STILL: f64 = 1e-3;

/// A line of the Log panel at sim time `t`: `name` says who or what (a scenario event's
/// action, `world-sim`, a process), `message` what happened.
pub fn log(t: f64, level: Level, name: &str, message: &str) -> Log {
    Log {
        timestamp: Some(stamp(t)),
        level: level as i32,
        message: message.to_string(),
        name: name.to_string(),
        file: String::new(),
        line: 0,
    }
}

/// Foxglove's Log level of a world event's level.
pub fn level(l: EventLevel) -> Level {
    match l {
        EventLevel::Debug => Level::Debug,
        EventLevel::Info => Level::Info,
        EventLevel::Warning => Level::Warning,
        EventLevel::Error => Level::Error,
    }
}

/// A world event as the recording's `/events` holds it and a live view shows it.
pub fn event(e: &TelemetryEvent) -> Log {
    log(e.time, level(e.level), &e.name, &e.text)
}

/// The robots: a sphere each and an arrow of its velocity (length = speed × 1 s); a
/// unicycle also gets a flat box along its heading (its wheelbase points sideways).
/// `gone` are robots that left since the last update: their entities are deleted.
pub fn robots(t: f64, robots: &[RobotPose], gone: &[u32]) -> SceneUpdate {
    let entities = robots
        .iter()
        .map(|r| {
            let [x, y] = r.position;
            let z = r.z + BODY / 2.0;
            let mut e = entity(t, format!("robot/{}", r.id));
            e.spheres.push(SpherePrimitive {
                pose: at(x, y, z),
                size: Some(Vector3 {
                    x: BODY,
                    y: BODY,
                    z: BODY,
                }),
                color: rgba(0.12, 0.47, 0.71, 1.0),
            });
            if let Some(h) = r.heading {
                let mut pose = at(x, y, r.z + BODY / 4.0);
                if let Some(p) = &mut pose {
                    p.orientation = heading(h);
                }
                e.cubes.push(CubePrimitive {
                    pose,
                    size: Some(Vector3 {
                        x: 2.0 * BODY,
                        y: BODY,
                        z: BODY / 2.0,
                    }),
                    color: rgba(0.08, 0.3, 0.45, 1.0),
                });
            }
            let speed = r.velocity[0].hypot(r.velocity[1]);
            if speed > STILL {
                let mut pose = at(x, y, z);
                if let Some(p) = &mut pose {
                    p.orientation = heading(r.velocity[1].atan2(r.velocity[0]));
                }
                let head = (0.3 * speed).min(0.15);
                e.arrows.push(ArrowPrimitive {
                    pose,
                    shaft_length: (speed - head).max(0.0),
                    shaft_diameter: 0.04,
                    head_length: head,
                    head_diameter: 0.1,
                    color: rgba(1.0, 0.5, 0.05, 1.0),
                });
            }
            e
        })
        .collect();
    SceneUpdate {
        deletions: deletions(t, "robot", gone),
        entities,
    }
}

/// Each robot's sensing range R_s (`rs/<id>`) and communication range R_c (`rc/<id>`)
/// as flat transparent discs on the ground.
pub fn ranges(
    t: f64,
    robots: &[RobotPose],
    gone: &[u32],
    sensing_radius: f64,
    comm_radius: f64,
) -> SceneUpdate {
    let disc = |r: &RobotPose, radius: f64, color: Option<Color>| CylinderPrimitive {
        pose: at(r.position[0], r.position[1], r.z + 0.01),
        size: Some(Vector3 {
            x: 2.0 * radius,
            y: 2.0 * radius,
            z: 0.01,
        }),
        bottom_scale: 1.0,
        top_scale: 1.0,
        color,
    };
    let mut entities = Vec::with_capacity(2 * robots.len());
    for r in robots {
        let mut s = entity(t, format!("rs/{}", r.id));
        s.cylinders
            .push(disc(r, sensing_radius, rgba(0.2, 0.7, 0.3, 0.15)));
        entities.push(s);
        let mut c = entity(t, format!("rc/{}", r.id));
        c.cylinders
            .push(disc(r, comm_radius, rgba(0.6, 0.4, 0.8, 0.06)));
        entities.push(c);
    }
    let mut dels = deletions(t, "rs", gone);
    dels.extend(deletions(t, "rc", gone));
    SceneUpdate {
        deletions: dels,
        entities,
    }
}

/// The radio links delivered in one tick: `heard` holds (receiver, sender) pairs. A pair
/// heard both ways is one solid line; a broadcast heard one way only (loss, or unequal
/// ranges) is a fainter line. Robots without a position are left out.
pub fn links(t: f64, positions: &BTreeMap<u32, [f64; 3]>, heard: &[(u32, u32)]) -> SceneUpdate {
    // Sorted vectors, not sets: this runs every tick over every link of the swarm.
    let mut directed = heard.to_vec();
    directed.sort_unstable();
    directed.dedup();
    let ids: Vec<u32> = positions.keys().copied().collect();
    let slot = |id: u32| ids.binary_search(&id).ok().map(|k| k as u32);
    let (mut both, mut one) = (Vec::new(), Vec::new());
    for &(a, b) in &directed {
        if a == b {
            continue;
        }
        let mutual = directed.binary_search(&(b, a)).is_ok();
        if mutual && a > b {
            continue; // drawn from (b, a)
        }
        let (Some(i), Some(j)) = (slot(a), slot(b)) else {
            continue;
        };
        let list = if mutual { &mut both } else { &mut one };
        list.extend([i, j]);
    }
    let points: Vec<Point3> = positions
        .values()
        .map(|p| Point3 {
            x: p[0],
            y: p[1],
            z: p[2] + 0.05,
        })
        .collect();
    let line = |indices: Vec<u32>, points: Vec<Point3>, color| LinePrimitive {
        r#type: line_primitive::Type::LineList as i32,
        pose: at(0.0, 0.0, 0.0),
        thickness: 0.02,
        scale_invariant: false,
        points,
        color,
        colors: Vec::new(),
        indices,
    };
    // A line without indices needs no points.
    let one_points = if one.is_empty() {
        Vec::new()
    } else {
        points.clone()
    };
    let both_points = if both.is_empty() { Vec::new() } else { points };
    let mut e = entity(t, "links".to_string());
    e.lines
        .push(line(both, both_points, rgba(0.3, 0.3, 0.3, 0.8)));
    e.lines
        .push(line(one, one_points, rgba(0.8, 0.2, 0.2, 0.5)));
    SceneUpdate {
        deletions: Vec::new(),
        entities: vec![e],
    }
}

/// The world's bounds and vector obstacles (`obstacle/<k>`, k its index), replacing
/// whatever obstacles were drawn before (an event may have removed some).
pub fn world(t: f64, bounds: [f64; 4], shapes: &[Shape]) -> SceneUpdate {
    let outline = |pts: Vec<[f64; 2]>, closed: bool, color| LinePrimitive {
        r#type: if closed {
            line_primitive::Type::LineLoop as i32
        } else {
            line_primitive::Type::LineStrip as i32
        },
        pose: at(0.0, 0.0, 0.0),
        thickness: 0.06,
        scale_invariant: false,
        points: pts
            .iter()
            .map(|p| Point3 {
                x: p[0],
                y: p[1],
                z: 0.02,
            })
            .collect(),
        color,
        colors: Vec::new(),
        indices: Vec::new(),
    };
    let [x0, y0, x1, y1] = bounds;
    let mut b = entity(t, "bounds".to_string());
    b.lines.push(outline(
        vec![[x0, y0], [x1, y0], [x1, y1], [x0, y1]],
        true,
        rgba(0.1, 0.1, 0.1, 1.0),
    ));
    let mut entities = vec![b];
    let dark = rgba(0.35, 0.2, 0.1, 1.0);
    for (k, s) in shapes.iter().enumerate() {
        let mut e = entity(t, format!("obstacle/{k}"));
        match s {
            Shape::Segment { a, b } => e.lines.push(outline(vec![*a, *b], false, dark)),
            Shape::Polygon { points } => e.lines.push(outline(points.clone(), true, dark)),
            Shape::Circle { center, radius } => e.cylinders.push(CylinderPrimitive {
                pose: at(center[0], center[1], 0.25),
                size: Some(Vector3 {
                    x: 2.0 * radius,
                    y: 2.0 * radius,
                    z: 0.5,
                }),
                bottom_scale: 1.0,
                top_scale: 1.0,
                color: rgba(0.35, 0.2, 0.1, 0.8),
            }),
        }
        entities.push(e);
    }
    SceneUpdate {
        deletions: vec![SceneEntityDeletion {
            timestamp: Some(stamp(t)),
            r#type: scene_entity_deletion::Type::All as i32,
            id: String::new(),
        }],
        entities,
    }
}

/// The terrain as a grid of cells with two fields: `height` [m] (float32) and `blocked`
/// (uint8: 1 where the slope exceeds the robots' maximum inclination). The 3D panel
/// colours it by either field. `slope` is [`Terrain::slope_obstacles`]' row-major mask;
/// a mask of the wrong length marks nothing.
pub fn terrain(t: f64, terrain: &Terrain, slope: &[bool]) -> Grid {
    let (w, h) = (terrain.width(), terrain.height());
    let mpp = terrain.metres_per_pixel();
    const CELL: usize = 5;
    let mut data = Vec::with_capacity(w * h * CELL);
    for j in 0..h {
        for i in 0..w {
            data.extend_from_slice(&(terrain.cell_z(i, j) as f32).to_le_bytes());
            let blocked = slope.len() == w * h && slope[j * w + i];
            data.push(u8::from(blocked));
        }
    }
    let field = |name: &str, offset, ty: foxglove::messages::packed_element_field::NumericType| {
        PackedElementField {
            name: name.to_string(),
            offset,
            r#type: ty as i32,
        }
    };
    use foxglove::messages::packed_element_field::NumericType;
    Grid {
        timestamp: Some(stamp(t)),
        frame_id: FRAME.to_string(),
        pose: at(0.0, 0.0, 0.0),
        column_count: w as u32,
        cell_size: Some(Vector2 { x: mpp, y: mpp }),
        row_stride: (w * CELL) as u32,
        cell_stride: CELL as u32,
        fields: vec![
            field("height", 0, NumericType::Float32),
            field("blocked", 4, NumericType::Uint8),
        ],
        data: data.into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(id: u32, x: f64, y: f64, vx: f64, vy: f64) -> RobotPose {
        RobotPose {
            id,
            position: [x, y],
            z: 0.5,
            velocity: [vx, vy],
            heading: None,
        }
    }

    #[test]
    fn stamps_are_sim_time_in_seconds_and_nanoseconds() {
        let s = stamp(12.05);
        assert_eq!(nanos(12.05), 12_050_000_000);
        assert_eq!(s, Timestamp::new(12, 50_000_000));
        assert_eq!(nanos(-1.0), 0);
        assert_eq!(nanos(f64::NAN), 0);
    }

    #[test]
    fn a_unicycle_gets_a_box_along_its_heading_and_a_point_none() {
        let mut u = pose(1, 2.0, 1.0, 0.0, 0.0);
        u.heading = Some(std::f64::consts::FRAC_PI_2);
        let scene = robots(1.0, &[u, pose(2, 0.0, 0.0, 0.0, 0.0)], &[]);
        let boxes = &scene.entities[0].cubes;
        assert_eq!(boxes.len(), 1);
        let q = boxes[0]
            .pose
            .as_ref()
            .and_then(|p| p.orientation.as_ref())
            .expect("orientation");
        // π/2 about z: (0, 0, sin π/4, cos π/4).
        assert!(
            (q.z - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-12,
            "{q:?}"
        );
        assert!(
            scene.entities[1].cubes.is_empty(),
            "a point has no heading box"
        );
    }

    #[test]
    fn a_robot_is_a_sphere_on_the_ground_with_an_arrow_along_its_velocity() {
        let u = robots(
            1.0,
            &[pose(3, 2.0, 1.0, 0.0, 0.5), pose(4, 0.0, 0.0, 0.0, 0.0)],
            &[9],
        );
        assert_eq!(u.entities.len(), 2);
        let e = &u.entities[0];
        assert_eq!(e.id, "robot/3");
        assert_eq!(e.frame_id, "world");
        let c = e.spheres[0]
            .pose
            .and_then(|p| p.position)
            .expect("position");
        assert_eq!((c.x, c.y, c.z), (2.0, 1.0, 0.5 + BODY / 2.0));
        // Heading +y: a quarter turn about z, arrow as long as the speed.
        let q = e.arrows[0]
            .pose
            .and_then(|p| p.orientation)
            .expect("orientation");
        assert!(
            (q.z - (std::f64::consts::FRAC_PI_4).sin()).abs() < 1e-12,
            "{q:?}"
        );
        let a = &e.arrows[0];
        assert!((a.shaft_length + a.head_length - 0.5).abs() < 1e-12);
        // A still robot has no arrow; a robot that left is deleted by id.
        assert!(u.entities[1].arrows.is_empty());
        assert_eq!(u.deletions.len(), 1);
        assert_eq!(u.deletions[0].id, "robot/9");
    }

    #[test]
    fn ranges_are_discs_of_the_sensing_and_communication_radii() {
        let u = ranges(0.0, &[pose(1, 0.0, 0.0, 0.0, 0.0)], &[2], 1.2, 3.2);
        let ids: Vec<&str> = u.entities.iter().map(|e| e.id.as_str()).collect();
        assert_eq!(ids, ["rs/1", "rc/1"]);
        let d = |k: usize| u.entities[k].cylinders[0].size.expect("size").x;
        assert_eq!((d(0), d(1)), (2.4, 6.4));
        let dels: Vec<&str> = u.deletions.iter().map(|d| d.id.as_str()).collect();
        assert_eq!(dels, ["rs/2", "rc/2"]);
    }

    #[test]
    fn a_link_heard_both_ways_is_one_line_and_a_one_way_link_another() {
        let pos: BTreeMap<u32, [f64; 3]> = [
            (1, [0.0, 0.0, 0.0]),
            (2, [1.0, 0.0, 0.0]),
            (3, [0.0, 1.0, 0.0]),
        ]
        .into();
        // 1↔2 both ways, 3 heard by 1 only, 7 has no body, 1 "hears itself".
        let u = links(0.5, &pos, &[(1, 2), (2, 1), (1, 3), (1, 7), (1, 1)]);
        let e = &u.entities[0];
        assert_eq!(e.id, "links");
        let seg = |k: usize| -> Vec<[f64; 2]> {
            let l = &e.lines[k];
            l.indices
                .iter()
                .map(|&i| [l.points[i as usize].x, l.points[i as usize].y])
                .collect()
        };
        assert_eq!(seg(0), [[0.0, 0.0], [1.0, 0.0]]);
        assert_eq!(seg(1), [[0.0, 0.0], [0.0, 1.0]]);
    }

    #[test]
    fn the_world_replaces_all_obstacles_with_the_current_ones() {
        let shapes = [
            Shape::Circle {
                center: [5.0, 5.0],
                radius: 1.0,
            },
            Shape::Segment {
                a: [0.0, 0.0],
                b: [1.0, 1.0],
            },
        ];
        let u = world(2.0, [0.0, 0.0, 10.0, 8.0], &shapes);
        assert_eq!(
            u.deletions[0].r#type,
            scene_entity_deletion::Type::All as i32
        );
        let ids: Vec<&str> = u.entities.iter().map(|e| e.id.as_str()).collect();
        assert_eq!(ids, ["bounds", "obstacle/0", "obstacle/1"]);
        assert_eq!(u.entities[0].lines[0].points.len(), 4);
        assert_eq!(u.entities[1].cylinders[0].size.expect("size").x, 2.0);
    }

    #[test]
    fn the_terrain_grid_packs_height_and_the_slope_mask_per_cell() {
        let t = Terrain::from_gray(2, 1, &[0, 255], 0.5, 2.0).expect("terrain");
        let g = terrain(0.0, &t, &[false, true]);
        assert_eq!((g.column_count, g.row_stride, g.cell_stride), (2, 10, 5));
        let z1 = f32::from_le_bytes(g.data[5..9].try_into().expect("4 bytes"));
        assert_eq!(z1, 2.0);
        assert_eq!((g.data[4], g.data[9]), (0, 1));
        assert_eq!(g.cell_size.expect("cell").x, 0.5);
    }
}
