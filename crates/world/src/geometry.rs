//! Vector obstacles — segments (thin walls), solid polygons, solid discs — and the exact
//! tests the world needs of them: containment, "does this straight move touch it", and
//! "where does this ray first hit it". The bounds' walls are a box handled separately by
//! [`crate::occupancy::Occupancy`] (the robot is always inside them).

use fluidswarm_scenario::ObstacleSpec;

/// Tolerance for "touching" [m]: a move that ends closer than this to a wall counts as
/// touching it, so rounding can never carry a body through.
pub const EPS: f64 = 1e-9;

/// An axis-aligned box `[xmin, ymin, xmax, ymax]`.
pub type Aabb = [f64; 4];

/// One vector obstacle.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// A wall with no thickness.
    Segment { a: [f64; 2], b: [f64; 2] },
    /// A solid polygon, vertices in order (either orientation).
    Polygon { points: Vec<[f64; 2]> },
    /// A solid disc.
    Circle { center: [f64; 2], radius: f64 },
}

fn sub(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}
fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}
fn cross(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

/// Distance from `p` to the segment `a`–`b`.
pub fn point_segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let ab = sub(b, a);
    let len2 = dot(ab, ab);
    let t = if len2 > 0.0 {
        (dot(sub(p, a), ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let q = [a[0] + t * ab[0], a[1] + t * ab[1]];
    let d = sub(p, q);
    d[0].hypot(d[1])
}

/// Smallest distance between segments `p`–`q` and `a`–`b` (0 if they cross).
pub fn segment_segment_distance(p: [f64; 2], q: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let r = sub(q, p);
    let s = sub(b, a);
    let denom = cross(r, s);
    if denom != 0.0 {
        let t = cross(sub(a, p), s) / denom;
        let u = cross(sub(a, p), r) / denom;
        if (0.0..=1.0).contains(&t) && (0.0..=1.0).contains(&u) {
            return 0.0;
        }
    }
    point_segment_distance(p, a, b)
        .min(point_segment_distance(q, a, b))
        .min(point_segment_distance(a, p, q))
        .min(point_segment_distance(b, p, q))
}

/// Distance along the ray `o + t·u` (u a unit vector, t ≥ 0) to segment `a`–`b`.
pub fn ray_segment(o: [f64; 2], u: [f64; 2], a: [f64; 2], b: [f64; 2]) -> Option<f64> {
    let s = sub(b, a);
    let denom = cross(u, s);
    let ao = sub(a, o);
    if denom.abs() < 1e-15 {
        // Parallel: a hit only if collinear; then the nearer end in front of the ray.
        if cross(ao, u).abs() > EPS {
            return None;
        }
        let ta = dot(ao, u);
        let tb = dot(sub(b, o), u);
        let (lo, hi) = if ta < tb { (ta, tb) } else { (tb, ta) };
        return if hi < 0.0 { None } else { Some(lo.max(0.0)) };
    }
    let t = cross(ao, s) / denom;
    let v = cross(ao, u) / denom;
    if t >= 0.0 && (0.0..=1.0).contains(&v) {
        Some(t)
    } else {
        None
    }
}

impl Shape {
    /// The shape of a scenario obstacle.
    pub fn from_spec(spec: &ObstacleSpec) -> Shape {
        match spec {
            ObstacleSpec::Segment { from, to } => Shape::Segment { a: *from, b: *to },
            ObstacleSpec::Polygon { points } => Shape::Polygon {
                points: points.clone(),
            },
            ObstacleSpec::Circle { center, radius } => Shape::Circle {
                center: *center,
                radius: *radius,
            },
        }
    }

    /// Every coordinate finite, radius > 0, polygons with ≥ 3 vertices.
    pub fn is_valid(&self) -> bool {
        let fin = |p: &[f64; 2]| p[0].is_finite() && p[1].is_finite();
        match self {
            Shape::Segment { a, b } => fin(a) && fin(b),
            Shape::Polygon { points } => points.len() >= 3 && points.iter().all(fin),
            Shape::Circle { center, radius } => fin(center) && radius.is_finite() && *radius > 0.0,
        }
    }

    /// Bounding box.
    pub fn aabb(&self) -> Aabb {
        match self {
            Shape::Segment { a, b } => [
                a[0].min(b[0]),
                a[1].min(b[1]),
                a[0].max(b[0]),
                a[1].max(b[1]),
            ],
            Shape::Polygon { points } => points.iter().fold(
                [
                    f64::INFINITY,
                    f64::INFINITY,
                    f64::NEG_INFINITY,
                    f64::NEG_INFINITY,
                ],
                |bb, p| {
                    [
                        bb[0].min(p[0]),
                        bb[1].min(p[1]),
                        bb[2].max(p[0]),
                        bb[3].max(p[1]),
                    ]
                },
            ),
            Shape::Circle { center, radius } => [
                center[0] - radius,
                center[1] - radius,
                center[0] + radius,
                center[1] + radius,
            ],
        }
    }

    fn edges(points: &[[f64; 2]]) -> impl Iterator<Item = ([f64; 2], [f64; 2])> + '_ {
        let n = points.len();
        (0..n).map(move |i| (points[i], points[(i + 1) % n]))
    }

    /// Whether `p` is inside the solid (even–odd rule for polygons). Segments have no
    /// inside.
    pub fn contains(&self, p: [f64; 2]) -> bool {
        match self {
            Shape::Segment { .. } => false,
            Shape::Circle { center, radius } => {
                let d = sub(p, *center);
                dot(d, d) < radius * radius
            }
            Shape::Polygon { points } => {
                let mut inside = false;
                for (a, b) in Shape::edges(points) {
                    if (a[1] > p[1]) != (b[1] > p[1]) {
                        let x = a[0] + (p[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
                        if p[0] < x {
                            inside = !inside;
                        }
                    }
                }
                inside
            }
        }
    }

    /// Distance from `p` to the shape's surface (0 inside a solid).
    pub fn distance(&self, p: [f64; 2]) -> f64 {
        match self {
            Shape::Segment { a, b } => point_segment_distance(p, *a, *b),
            Shape::Circle { center, radius } => {
                let d = sub(p, *center);
                (d[0].hypot(d[1]) - radius).max(0.0)
            }
            Shape::Polygon { points } => {
                if self.contains(p) {
                    0.0
                } else {
                    Shape::edges(points)
                        .map(|(a, b)| point_segment_distance(p, a, b))
                        .fold(f64::INFINITY, f64::min)
                }
            }
        }
    }

    /// Whether the straight move `p`→`q` touches the shape (comes within [`EPS`] of it).
    pub fn blocks_move(&self, p: [f64; 2], q: [f64; 2]) -> bool {
        match self {
            Shape::Segment { a, b } => segment_segment_distance(p, q, *a, *b) <= EPS,
            Shape::Circle { center, radius } => {
                point_segment_distance(*center, p, q) <= radius + EPS
            }
            Shape::Polygon { points } => {
                self.contains(q)
                    || self.contains(p)
                    || Shape::edges(points)
                        .any(|(a, b)| segment_segment_distance(p, q, a, b) <= EPS)
            }
        }
    }

    /// Distance along the ray `o + t·u` (u a unit vector) to the first point of the shape;
    /// 0 when `o` is inside a solid.
    pub fn ray_hit(&self, o: [f64; 2], u: [f64; 2]) -> Option<f64> {
        match self {
            Shape::Segment { a, b } => ray_segment(o, u, *a, *b),
            Shape::Circle { center, radius } => {
                let oc = sub(o, *center);
                let c = dot(oc, oc) - radius * radius;
                if c < 0.0 {
                    return Some(0.0);
                }
                let bq = dot(oc, u);
                let disc = bq * bq - c;
                if disc < 0.0 {
                    return None;
                }
                let t = -bq - disc.sqrt();
                (t >= 0.0).then_some(t)
            }
            Shape::Polygon { points } => {
                if self.contains(o) {
                    return Some(0.0);
                }
                Shape::edges(points)
                    .filter_map(|(a, b)| ray_segment(o, u, a, b))
                    .reduce(f64::min)
            }
        }
    }
}

/// Whether two boxes overlap (closed).
pub fn aabb_overlap(a: &Aabb, b: &Aabb) -> bool {
    a[0] <= b[2] && b[0] <= a[2] && a[1] <= b[3] && b[1] <= a[3]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn containment_and_distance() {
        let sq = Shape::Polygon {
            points: vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]],
        };
        assert!(sq.contains([0.5, 0.5]));
        assert!(!sq.contains([1.5, 0.5]));
        assert!((sq.distance([1.5, 0.5]) - 0.5).abs() < 1e-12);
        let c = Shape::Circle {
            center: [0.0, 0.0],
            radius: 1.0,
        };
        assert!(c.contains([0.5, 0.5]));
        assert!((c.distance([2.0, 0.0]) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn rays_hit_the_nearest_surface() {
        let c = Shape::Circle {
            center: [3.0, 0.0],
            radius: 1.0,
        };
        assert!((c.ray_hit([0.0, 0.0], [1.0, 0.0]).expect("hit") - 2.0).abs() < 1e-12);
        assert!(c.ray_hit([0.0, 0.0], [-1.0, 0.0]).is_none());
        let s = Shape::Segment {
            a: [1.0, -1.0],
            b: [1.0, 1.0],
        };
        assert!((s.ray_hit([0.0, 0.0], [1.0, 0.0]).expect("hit") - 1.0).abs() < 1e-12);
        assert!(s.ray_hit([0.0, 0.0], [0.0, 1.0]).is_none());
        let sq = Shape::Polygon {
            points: vec![[2.0, -1.0], [4.0, -1.0], [4.0, 1.0], [2.0, 1.0]],
        };
        assert!((sq.ray_hit([0.0, 0.0], [1.0, 0.0]).expect("hit") - 2.0).abs() < 1e-12);
    }

    #[test]
    fn moves_through_thin_walls_are_caught() {
        let s = Shape::Segment {
            a: [1.0, -1.0],
            b: [1.0, 1.0],
        };
        assert!(s.blocks_move([0.9, 0.0], [1.1, 0.0]));
        assert!(!s.blocks_move([0.5, 0.0], [0.9, 0.0]));
        let sq = Shape::Polygon {
            points: vec![[0.0, 0.0], [0.1, 0.0], [0.1, 2.0], [0.0, 2.0]],
        };
        assert!(
            sq.blocks_move([-1.0, 1.0], [1.0, 1.0]),
            "jumping over a thin block"
        );
    }
}
