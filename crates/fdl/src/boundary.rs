//! Obstacle boundary conditions (App. A.1–A.2, App. B eq. 9).
//!
//! The robot senses obstacle points as range and bearing. Points close to each other in
//! bearing order form one surface; each surface's local tangent is the line through its
//! nearest point and that point's nearest neighbour on the surface (Fig. 47's x1, x2), or,
//! for a lone point, the line through it perpendicular to the robot (Ch. 4.3.5).

use nalgebra::Vector2;

use crate::params::FluidParams;
use crate::types::ObstaclePoint;

/// One obstacle surface as the robot reasons about it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Surface {
    /// Unit normal from the surface toward the robot.
    pub normal: Vector2<f64>,
    /// Perpendicular distance d from the robot to the surface [m] ((43)'s d).
    pub distance: f64,
}

/// Points farther apart than this fraction of R_s start a new surface.
const SURFACE_GAP_FRACTION: f64 = 0.5;

/// Group sensed points into surfaces, nearest first. Non-finite points and points beyond
/// R_s are skipped; the count of skipped points is returned too.
pub fn surfaces(points: &[ObstaclePoint], params: &FluidParams) -> (Vec<Surface>, u32) {
    let rs = params.sensing_radius;
    let mut rejected = 0;
    let mut pts: Vec<(f64, Vector2<f64>)> = Vec::with_capacity(points.len());
    for p in points {
        if !(p.range.is_finite() && p.bearing.is_finite()) || p.range < 0.0 {
            rejected += 1;
            continue;
        }
        if p.range > rs {
            continue;
        }
        let bearing = p.bearing.rem_euclid(std::f64::consts::TAU);
        pts.push((bearing, p.offset()));
    }
    if pts.is_empty() {
        return (Vec::new(), rejected);
    }
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));

    // Split the bearing-ordered ring into runs of nearby points; the ring is cyclic, so
    // start the walk just after the widest gap.
    let n = pts.len();
    let gap = SURFACE_GAP_FRACTION * rs;
    let mut start = 0;
    let mut widest = -1.0;
    for i in 0..n {
        let d = (pts[(i + 1) % n].1 - pts[i].1).norm();
        if d > widest {
            widest = d;
            start = (i + 1) % n;
        }
    }
    let mut runs: Vec<Vec<Vector2<f64>>> = Vec::new();
    let mut current = vec![pts[start].1];
    for step in 1..n {
        let p = pts[(start + step) % n].1;
        let last = current[current.len() - 1];
        if (p - last).norm() > gap {
            runs.push(std::mem::take(&mut current));
        }
        current.push(p);
    }
    runs.push(current);

    let mut out: Vec<Surface> = runs.iter().filter_map(|run| surface_of(run)).collect();
    out.sort_by(|a, b| a.distance.total_cmp(&b.distance));
    (out, rejected)
}

/// The surface a run of points (in bearing order, relative to the robot) describes.
fn surface_of(run: &[Vector2<f64>]) -> Option<Surface> {
    let (i1, p1) = run
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.norm_squared().total_cmp(&b.1.norm_squared()))?;
    let r1 = p1.norm();
    // x2: the nearer of x1's two neighbours along the surface.
    let candidates = [i1.checked_sub(1), Some(i1 + 1).filter(|&i| i < run.len())];
    let p2 = candidates
        .iter()
        .flatten()
        .map(|&i| run[i])
        .filter(|p| (p - p1).norm() > 1e-9)
        .min_by(|a, b| a.norm_squared().total_cmp(&b.norm_squared()));
    if let Some(p2) = p2 {
        let t = (p2 - p1).normalize();
        // Foot of the perpendicular from the robot (origin) to the line x1 + s·t.
        let foot = p1 - t * p1.dot(&t);
        let d = foot.norm();
        if d > 1e-12 {
            return Some(Surface {
                normal: -foot / d,
                distance: d,
            });
        }
    }
    if r1 > 1e-12 {
        // A lone point: the surface passes through it, perpendicular to the robot.
        Some(Surface {
            normal: -p1 / r1,
            distance: r1,
        })
    } else {
        None
    }
}

/// Proximity factor k of (43) with the approach bias of App. B eq. (9): d' = d − B,
/// k = d'/(2R_s − d'), clamped to [0, 1] (1 beyond R_s, 0 at d' ≤ 0).
pub fn proximity(distance: f64, params: &FluidParams) -> f64 {
    let rs = params.sensing_radius;
    let d = distance - params.approach_bias;
    if d >= rs {
        return 1.0;
    }
    if d <= 0.0 {
        return 0.0;
    }
    (d / (2.0 * rs - d)).clamp(0.0, 1.0)
}

/// Thermal boundary condition (46): T = T_amb + (1 − k)(T_b − T_amb) with
/// T_b = ratio·T_amb; with the default ratio 2 this is the thesis's T_amb + (1 − k)T_amb.
pub fn temperature(k: f64, params: &FluidParams) -> f64 {
    let t_amb = params.ambient_temperature;
    t_amb + (1.0 - k) * (params.boundary_temperature_ratio - 1.0) * t_amb
}

/// Normal avoidance force (45): A/(k + 0.001) along the surface normal, away from it.
pub fn avoidance_force(surface: &Surface, k: f64, params: &FluidParams) -> Vector2<f64> {
    surface.normal * (params.normal_avoidance / (k + 0.001))
}

/// Velocity boundary condition (42)–(44) for one surface.
///
/// Approaching the surface, (44): V_obs = kV + (1 − k)e^{−Mμ}V∥ — the normal part fades
/// as d → 0 and the tangential part survives unless viscous. Moving away, the normal part
/// is left alone (the no-penetration condition constrains approach only; applying (44)
/// to a receding robot would pin it to the wall) and only the viscous factor acts on V∥.
pub fn apply_velocity(
    v: Vector2<f64>,
    surface: &Surface,
    k: f64,
    wall_viscosity: f64,
    params: &FluidParams,
) -> Vector2<f64> {
    let n = surface.normal;
    let v_normal = n * v.dot(&n);
    let v_parallel = v - v_normal;
    let slip = (-params.wall_viscous_factor * wall_viscosity).exp();
    if v.dot(&n) < 0.0 {
        v * k + v_parallel * ((1.0 - k) * slip)
    } else {
        v_normal + v_parallel * (k + (1.0 - k) * slip)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn wall_below(distance: f64) -> Vec<ObstaclePoint> {
        // A wall along y = −distance seen by a fan of rays pointing down.
        (-6..=6)
            .map(|i| {
                let x = i as f64 * 0.05;
                let off = Vector2::new(x, -distance);
                ObstaclePoint {
                    range: off.norm(),
                    bearing: off.y.atan2(off.x),
                }
            })
            .collect()
    }

    #[test]
    fn k_by_hand() {
        let p = FluidParams {
            sensing_radius: 0.8,
            ..Default::default()
        };
        assert_eq!(proximity(0.8, &p), 1.0);
        assert_eq!(proximity(2.0, &p), 1.0);
        assert_eq!(proximity(0.0, &p), 0.0);
        // d = 0.4: 0.4 / 1.2 = 1/3.
        assert!((proximity(0.4, &p) - 1.0 / 3.0).abs() < 1e-12);
        let biased = FluidParams {
            approach_bias: 0.2,
            ..p
        };
        // d' = 0.2: 0.2 / 1.4.
        assert!((proximity(0.4, &biased) - 0.2 / 1.4).abs() < 1e-12);
        assert_eq!(proximity(0.1, &biased), 0.0);
    }

    #[test]
    fn a_flat_wall_is_one_surface_at_the_right_distance() {
        let p = FluidParams::default();
        let (s, rejected) = surfaces(&wall_below(0.3), &p);
        assert_eq!(rejected, 0);
        assert_eq!(s.len(), 1);
        assert!((s[0].distance - 0.3).abs() < 1e-9);
        assert!((s[0].normal - Vector2::new(0.0, 1.0)).norm() < 1e-9);
    }

    #[test]
    fn a_lone_point_gives_the_normal_through_the_robot() {
        let p = FluidParams::default();
        let pts = [ObstaclePoint {
            range: 0.5,
            bearing: PI / 4.0,
        }];
        let (s, _) = surfaces(&pts, &p);
        assert_eq!(s.len(), 1);
        assert!((s[0].distance - 0.5).abs() < 1e-12);
        let expected = -Vector2::new(1.0, 1.0).normalize();
        assert!((s[0].normal - expected).norm() < 1e-12);
    }

    #[test]
    fn two_walls_of_a_corner_are_two_surfaces() {
        let p = FluidParams::default();
        let mut pts = wall_below(0.3);
        // A wall along x = 0.6 to the right.
        for i in -3..=3 {
            let off = Vector2::new(0.6, i as f64 * 0.05 + 0.3);
            pts.push(ObstaclePoint {
                range: off.norm(),
                bearing: off.y.atan2(off.x),
            });
        }
        let (s, _) = surfaces(&pts, &p);
        assert_eq!(s.len(), 2, "{s:?}");
        assert!(s[0].distance < s[1].distance);
    }

    #[test]
    fn bad_points_are_rejected_not_trusted() {
        let p = FluidParams::default();
        let pts = [
            ObstaclePoint {
                range: f64::NAN,
                bearing: 0.0,
            },
            ObstaclePoint {
                range: 0.3,
                bearing: f64::INFINITY,
            },
            ObstaclePoint {
                range: -1.0,
                bearing: 0.0,
            },
        ];
        let (s, rejected) = surfaces(&pts, &p);
        assert!(s.is_empty());
        assert_eq!(rejected, 3);
    }

    #[test]
    fn temperature_rises_to_the_surface_temperature() {
        let p = FluidParams::default();
        assert_eq!(temperature(1.0, &p), 1.0);
        assert_eq!(temperature(0.0, &p), 2.0);
        assert_eq!(temperature(0.5, &p), 1.5);
        // The surface stays hotter than the robots whatever T_amb is.
        let warm = FluidParams {
            ambient_temperature: 3.0,
            boundary_temperature_ratio: 3.0,
            ..p
        };
        assert_eq!(temperature(1.0, &warm), 3.0);
        assert_eq!(temperature(0.0, &warm), 9.0);
    }

    #[test]
    fn normal_velocity_vanishes_at_the_wall_tangential_survives_when_inviscid() {
        let p = FluidParams::default();
        let s = Surface {
            normal: Vector2::new(0.0, 1.0),
            distance: 0.0,
        };
        let v = Vector2::new(1.0, -1.0); // toward the wall and along it
        for d in [0.4, 0.1, 0.01, 0.0] {
            let k = proximity(d, &p);
            let out = apply_velocity(v, &Surface { distance: d, ..s }, k, 0.0, &p);
            // Normal component is k·v⊥ → 0; tangential is k·v∥ + (1 − k)·v∥ = v∥.
            assert!((out.y - k * v.y).abs() < 1e-12);
            assert!((out.x - 1.0).abs() < 1e-12);
        }
        // Viscous: the tangential part decays with μ as e^{−Mμ} at the wall.
        let mut last = f64::INFINITY;
        for mu in [0.0, 0.05, 0.1, 0.5] {
            let out = apply_velocity(v, &s, 0.0, mu, &p);
            assert_eq!(out.y, 0.0);
            assert!((out.x - (-p.wall_viscous_factor * mu).exp()).abs() < 1e-12);
            assert!(out.x < last || mu == 0.0);
            last = out.x;
        }
    }

    #[test]
    fn a_receding_robot_keeps_its_normal_velocity() {
        let p = FluidParams::default();
        let s = Surface {
            normal: Vector2::new(0.0, 1.0),
            distance: 0.05,
        };
        let v = Vector2::new(0.5, 1.0);
        let out = apply_velocity(v, &s, proximity(0.05, &p), 0.0, &p);
        assert_eq!(out, v);
    }

    #[test]
    fn avoidance_force_by_hand() {
        let p = FluidParams::default(); // A = 2
        let s = Surface {
            normal: Vector2::new(-1.0, 0.0),
            distance: 0.4,
        };
        let f = avoidance_force(&s, 0.5, &p);
        assert!((f.x + 2.0 / 0.501).abs() < 1e-12 && f.y == 0.0);
    }
}
