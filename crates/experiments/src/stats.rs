//! The statistics the checks use, over one [`Run`]. Each says exactly what it averages.

use crate::run::{Frame, Pose, Run};

/// Mean of `xs` (NaN when empty).
pub fn mean(xs: impl IntoIterator<Item = f64>) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for x in xs {
        s += x;
        n += 1;
    }
    if n == 0 {
        f64::NAN
    } else {
        s / n as f64
    }
}

/// Value of metric `col` at the sample nearest to `t`.
pub fn metric_at(run: &Run, col: &str, t: f64) -> f64 {
    run.series(col)
        .ok()
        .and_then(|s| {
            s.into_iter()
                .min_by(|a, b| (a.0 - t).abs().total_cmp(&(b.0 - t).abs()))
        })
        .map_or(f64::NAN, |(_, v)| v)
}

/// Value of metric `col` at the last sample.
pub fn metric_end(run: &Run, col: &str) -> f64 {
    run.series(col)
        .ok()
        .and_then(|s| s.last().copied())
        .map_or(f64::NAN, |(_, v)| v)
}

/// Mean of metric `col` over the samples with t0 ≤ t ≤ t1.
pub fn metric_mean(run: &Run, col: &str, t0: f64, t1: f64) -> f64 {
    run.series(col).map_or(f64::NAN, |s| {
        mean(
            s.into_iter()
                .filter(|(t, _)| *t >= t0 && *t <= t1)
                .map(|(_, v)| v),
        )
    })
}

/// Largest value of metric `col` with t0 ≤ t ≤ t1, and its time.
pub fn metric_max(run: &Run, col: &str, t0: f64, t1: f64) -> (f64, f64) {
    run.series(col)
        .ok()
        .and_then(|s| {
            s.into_iter()
                .filter(|(t, _)| *t >= t0 && *t <= t1)
                .max_by(|a, b| a.1.total_cmp(&b.1))
        })
        .map_or((f64::NAN, f64::NAN), |(t, v)| (v, t))
}

/// First time ≥ `after` at which metric `col` reaches `level` (NaN if never).
pub fn first_reaching(run: &Run, col: &str, after: f64, level: f64) -> f64 {
    run.series(col)
        .ok()
        .and_then(|s| {
            s.into_iter()
                .find(|(t, v)| *t >= after && *v >= level)
                .map(|(t, _)| t)
        })
        .unwrap_or(f64::NAN)
}

/// Frames with t0 ≤ t ≤ t1.
pub fn frames(run: &Run, t0: f64, t1: f64) -> impl Iterator<Item = &Frame> {
    run.frames.iter().filter(move |f| f.t >= t0 && f.t <= t1)
}

/// Centroid of the robots of a frame.
pub fn centroid(f: &Frame) -> [f64; 2] {
    [
        mean(f.robots.iter().map(|r| r.p[0])),
        mean(f.robots.iter().map(|r| r.p[1])),
    ]
}

/// Fraction of the robots of a frame within `r` of `point`.
pub fn fraction_within(f: &Frame, point: [f64; 2], r: f64) -> f64 {
    if f.robots.is_empty() {
        return f64::NAN;
    }
    let n = f
        .robots
        .iter()
        .filter(|p| (p.p[0] - point[0]).hypot(p.p[1] - point[1]) <= r)
        .count();
    n as f64 / f.robots.len() as f64
}

/// Fraction of the box `[x0, y0, x1, y1]` (0.1 m cells, by centre) inside any robot's
/// disc of `radius`, averaged over the frames with t0 ≤ t ≤ t1 sampled every `every` s.
pub fn box_fill(run: &Run, bx: [f64; 4], radius: f64, t0: f64, t1: f64, every: f64) -> f64 {
    let cell = 0.1;
    let nx = ((bx[2] - bx[0]) / cell).round().max(1.0) as usize;
    let ny = ((bx[3] - bx[1]) / cell).round().max(1.0) as usize;
    let mut next = t0;
    let mut fills = Vec::new();
    for f in frames(run, t0, t1) {
        if f.t + 1e-9 < next {
            continue;
        }
        next = f.t + every;
        let mut covered = 0usize;
        for j in 0..ny {
            let y = bx[1] + (j as f64 + 0.5) * cell;
            for i in 0..nx {
                let x = bx[0] + (i as f64 + 0.5) * cell;
                if f.robots
                    .iter()
                    .any(|p| (p.p[0] - x).hypot(p.p[1] - y) <= radius)
                {
                    covered += 1;
                }
            }
        }
        fills.push(covered as f64 / (nx * ny) as f64);
    }
    mean(fills)
}

/// Mean over the frames with t ≥ t0 and a swarm mean speed above `moving` of the mean
/// speed of the robots `near` selects, and of the others: (near, far).
pub fn speed_split(run: &Run, t0: f64, moving: f64, near: impl Fn(&Pose) -> bool) -> (f64, f64) {
    let mut a = Vec::new();
    let mut b = Vec::new();
    for f in frames(run, t0, f64::INFINITY) {
        if mean(f.robots.iter().map(Pose::speed)) <= moving {
            continue;
        }
        let (n, o): (Vec<&Pose>, Vec<&Pose>) = f.robots.iter().partition(|p| near(p));
        if !n.is_empty() && !o.is_empty() {
            a.push(mean(n.iter().map(|p| p.speed())));
            b.push(mean(o.iter().map(|p| p.speed())));
        }
    }
    (mean(a), mean(b))
}

/// Σ v_x / Σ |v| over the robots moving faster than 0.05 m/s in the frames with t ≥ t0:
/// 1 when every robot moves straight along +x.
pub fn directionality(run: &Run, t0: f64) -> f64 {
    let (mut vx, mut v) = (0.0, 0.0);
    for f in frames(run, t0, f64::INFINITY) {
        for p in f.robots.iter().filter(|p| p.speed() > 0.05) {
            vx += p.v[0];
            v += p.speed();
        }
    }
    if v > 0.0 {
        vx / v
    } else {
        f64::NAN
    }
}

/// Mean v_x of the robots `select` picks, over the frames with t ≥ t0.
pub fn mean_vx(run: &Run, t0: f64, select: impl Fn(&Pose) -> bool) -> f64 {
    mean(
        frames(run, t0, f64::INFINITY)
            .flat_map(|f| f.robots.iter().filter(|p| select(p)).map(|p| p.v[0])),
    )
}

/// Distance from `p` to the polyline through `points`.
pub fn polyline_distance(p: [f64; 2], points: &[[f64; 2]]) -> f64 {
    points
        .windows(2)
        .map(|w| {
            let (a, b) = (w[0], w[1]);
            let d = [b[0] - a[0], b[1] - a[1]];
            let l2 = d[0] * d[0] + d[1] * d[1];
            let s = if l2 > 0.0 {
                (((p[0] - a[0]) * d[0] + (p[1] - a[1]) * d[1]) / l2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            (p[0] - a[0] - s * d[0]).hypot(p[1] - a[1] - s * d[1])
        })
        .fold(f64::INFINITY, f64::min)
}

/// For every robot that ever reaches x ≥ `x`, its y at the first frame it does.
pub fn first_crossing_y(run: &Run, x: f64) -> Vec<f64> {
    let mut seen = std::collections::BTreeMap::new();
    for f in &run.frames {
        for p in f.robots.iter().filter(|p| p.p[0] >= x) {
            seen.entry(p.id).or_insert(p.p[1]);
        }
    }
    seen.into_values().collect()
}

/// Median of `xs` (NaN when empty).
pub fn median(mut xs: Vec<f64>) -> f64 {
    if xs.is_empty() {
        return f64::NAN;
    }
    xs.sort_by(f64::total_cmp);
    let n = xs.len();
    if n % 2 == 1 {
        xs[n / 2]
    } else {
        0.5 * (xs[n / 2 - 1] + xs[n / 2])
    }
}

/// Number of robots of a frame inside the box `[x0, y0, x1, y1]`.
pub fn count_in(f: &Frame, bx: [f64; 4]) -> usize {
    f.robots
        .iter()
        .filter(|p| p.p[0] >= bx[0] && p.p[0] <= bx[2] && p.p[1] >= bx[1] && p.p[1] <= bx[3])
        .count()
}

/// Largest distance from robot `id` to any other robot over all frames.
pub fn max_distance_from(run: &Run, id: u32) -> f64 {
    let mut worst: f64 = 0.0;
    for f in &run.frames {
        let Some(me) = f.robots.iter().find(|p| p.id == id) else {
            continue;
        };
        for p in f.robots.iter().filter(|p| p.id != id) {
            worst = worst.max((p.p[0] - me.p[0]).hypot(p.p[1] - me.p[1]));
        }
    }
    worst
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polyline_distance_is_to_the_nearest_segment() {
        let path = [[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]];
        assert_eq!(polyline_distance([5.0, 2.0], &path), 2.0);
        assert_eq!(polyline_distance([12.0, 5.0], &path), 2.0);
        assert_eq!(polyline_distance([-3.0, 4.0], &path), 5.0);
    }

    #[test]
    fn median_of_odd_and_even_counts() {
        assert_eq!(median(vec![3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(vec![4.0, 1.0, 2.0, 3.0]), 2.5);
        assert!(median(Vec::new()).is_nan());
    }

    #[test]
    fn mean_of_nothing_is_nan() {
        assert!(mean(std::iter::empty()).is_nan());
        assert_eq!(mean([1.0, 2.0, 6.0]), 3.0);
    }
}
