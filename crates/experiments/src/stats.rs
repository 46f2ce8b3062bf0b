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

/// Value of metric `col` at the sample nearest to `t` (NaN when the run ended before
/// `t`).
pub fn metric_at(run: &Run, col: &str, t: f64) -> f64 {
    if !run.reached(t) {
        return f64::NAN;
    }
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

/// Mean of metric `col` over the samples with t0 ≤ t ≤ t1 (NaN when the run ended
/// before t1, as for every windowed statistic here).
pub fn metric_mean(run: &Run, col: &str, t0: f64, t1: f64) -> f64 {
    if !run.reached(t1) {
        return f64::NAN;
    }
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
    if !run.reached(t1) {
        return (f64::NAN, f64::NAN);
    }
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

/// Frames with t0 ≤ t ≤ t1; none when the run ended before t1.
pub fn frames(run: &Run, t0: f64, t1: f64) -> impl Iterator<Item = &Frame> {
    let reached = run.reached(t1);
    run.frames
        .iter()
        .filter(move |f| reached && f.t >= t0 && f.t <= t1)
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
    f.robots.iter().filter(|p| inside(p.p, bx)).count()
}

/// Largest distance from robot `id` to any other robot over all frames.
pub fn max_distance_from(run: &Run, id: u32) -> f64 {
    // NaN, not 0, when the robot is in no frame: its absence must fail a check.
    let mut worst = f64::NAN;
    for f in &run.frames {
        let Some(me) = f.robots.iter().find(|p| p.id == id) else {
            continue;
        };
        worst = worst.max(0.0);
        for p in f.robots.iter().filter(|p| p.id != id) {
            worst = worst.max((p.p[0] - me.p[0]).hypot(p.p[1] - me.p[1]));
        }
    }
    worst
}

/// Ids of the robots outside the room `[x0, y0, x1, y1]` in some frame with t0 ≤ t ≤ t1
/// (nodes that escaped), sorted.
pub fn escaped(run: &Run, room: [f64; 4], t0: f64, t1: f64) -> Vec<u32> {
    let mut out: Vec<u32> = frames(run, t0, t1)
        .flat_map(|f| {
            f.robots
                .iter()
                .filter(move |p| !inside(p.p, room))
                .map(|p| p.id)
        })
        .collect();
    out.sort_unstable();
    out.dedup();
    out
}

fn inside(p: [f64; 2], bx: [f64; 4]) -> bool {
    p[0] >= bx[0] && p[0] <= bx[2] && p[1] >= bx[1] && p[1] <= bx[3]
}

/// Of the robots of the last frame, the fraction that came within `r` of `point` in some
/// frame (NaN without robots).
pub fn fraction_visited(run: &Run, point: [f64; 2], r: f64) -> f64 {
    let Some(last) = run.frames.last() else {
        return f64::NAN;
    };
    let mut seen = std::collections::BTreeSet::new();
    for f in &run.frames {
        for p in &f.robots {
            if (p.p[0] - point[0]).hypot(p.p[1] - point[1]) <= r {
                seen.insert(p.id);
            }
        }
    }
    if last.robots.is_empty() {
        return f64::NAN;
    }
    last.robots.iter().filter(|p| seen.contains(&p.id)).count() as f64 / last.robots.len() as f64
}

/// The smallest, over the frames with t0 ≤ t ≤ t1 in which robot `id` is present, of the
/// fraction of the other robots within `r` of it; NaN when it is in no such frame.
pub fn min_fraction_near(run: &Run, id: u32, r: f64, t0: f64, t1: f64) -> f64 {
    let mut worst = f64::NAN;
    for f in frames(run, t0, t1) {
        let Some(me) = f.robots.iter().find(|p| p.id == id) else {
            continue;
        };
        let others: Vec<&Pose> = f.robots.iter().filter(|p| p.id != id).collect();
        if others.is_empty() {
            continue;
        }
        let near = others
            .iter()
            .filter(|p| (p.p[0] - me.p[0]).hypot(p.p[1] - me.p[1]) <= r)
            .count() as f64
            / others.len() as f64;
        worst = if worst.is_nan() {
            near
        } else {
            worst.min(near)
        };
    }
    worst
}

/// The smallest, over the samples of `heard.csv` with t0 ≤ t ≤ t1 in which robot `id` is
/// present, of the fraction of the other robots that the radio delivered its broadcast
/// to; NaN when it is in no such sample or the run ended before t1.
pub fn min_fraction_heard(run: &Run, id: u32, t0: f64, t1: f64) -> f64 {
    if !run.reached(t1) {
        return f64::NAN;
    }
    let mut worst = f64::NAN;
    let mut k = 0;
    while k < run.heard.len() {
        let t = run.heard[k].0;
        let same = run.heard[k..].iter().take_while(|h| h.0 == t).count();
        let sample = &run.heard[k..k + same];
        k += same;
        if t < t0 || t > t1 || same < 2 {
            continue;
        }
        if let Some(&(_, _, n)) = sample.iter().find(|h| h.1 == id) {
            let f = f64::from(n) / (same - 1) as f64;
            worst = if worst.is_nan() { f } else { worst.min(f) };
        }
    }
    worst
}

/// Each robot's distance to its nearest other robot in a frame (empty with < 2 robots).
pub fn nearest_distances(f: &Frame) -> Vec<f64> {
    f.robots
        .iter()
        .filter_map(|a| {
            f.robots
                .iter()
                .filter(|b| b.id != a.id)
                .map(|b| (a.p[0] - b.p[0]).hypot(a.p[1] - b.p[1]))
                .min_by(f64::total_cmp)
        })
        .collect()
}

/// The frame with only the robots inside the box `[x0, y0, x1, y1]`.
pub fn within_box(f: &Frame, bx: [f64; 4]) -> Frame {
    Frame {
        t: f.t,
        robots: f
            .robots
            .iter()
            .filter(|p| inside(p.p, bx))
            .copied()
            .collect(),
    }
}

/// Pearson correlation of metrics `a` and `b` over the samples with t0 ≤ t ≤ t1 (NaN
/// with fewer than 3 samples or a constant series).
pub fn correlation(run: &Run, a: &str, b: &str, t0: f64, t1: f64) -> f64 {
    let (Ok(sa), Ok(sb)) = (run.series(a), run.series(b)) else {
        return f64::NAN;
    };
    if !run.reached(t1) {
        return f64::NAN;
    }
    let pairs: Vec<(f64, f64)> = sa
        .iter()
        .zip(&sb)
        .filter(|((t, x), (_, y))| *t >= t0 && *t <= t1 && x.is_finite() && y.is_finite())
        .map(|((_, x), (_, y))| (*x, *y))
        .collect();
    if pairs.len() < 3 {
        return f64::NAN;
    }
    let mx = mean(pairs.iter().map(|p| p.0));
    let my = mean(pairs.iter().map(|p| p.1));
    let cov: f64 = pairs.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let vx: f64 = pairs.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let vy: f64 = pairs.iter().map(|p| (p.1 - my).powi(2)).sum();
    if vx <= 0.0 || vy <= 0.0 {
        return f64::NAN;
    }
    cov / (vx * vy).sqrt()
}

/// Standard deviation of metric `col` about its moving mean over `window` s (its
/// fluctuation, with the trend taken out), over the samples with t0 ≤ t ≤ t1.
pub fn fluctuation(run: &Run, col: &str, t0: f64, t1: f64, window: f64) -> f64 {
    let Ok(s) = run.series(col) else {
        return f64::NAN;
    };
    if !run.reached(t1) {
        return f64::NAN;
    }
    let inside: Vec<(f64, f64)> = s
        .into_iter()
        .filter(|(t, v)| *t >= t0 && *t <= t1 && v.is_finite())
        .collect();
    let resid: Vec<f64> = inside
        .iter()
        .map(|(t, v)| {
            let m = mean(
                inside
                    .iter()
                    .filter(|(u, _)| (u - t).abs() <= window / 2.0)
                    .map(|(_, w)| *w),
            );
            v - m
        })
        .collect();
    if resid.len() < 2 {
        return f64::NAN;
    }
    (mean(resid.iter().map(|r| r * r))).sqrt()
}

/// Smallest value of metric `col` over t0 ≤ t ≤ t1 (NaN when there is none).
pub fn metric_min(run: &Run, col: &str, t0: f64, t1: f64) -> f64 {
    if !run.reached(t1) {
        return f64::NAN;
    }
    run.series(col).map_or(f64::NAN, |s| {
        s.into_iter()
            .filter(|(t, v)| *t >= t0 && *t <= t1 && v.is_finite())
            .map(|(_, v)| v)
            .fold(f64::NAN, f64::min)
    })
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

    fn pose(id: u32, x: f64, y: f64) -> Pose {
        Pose {
            id,
            p: [x, y],
            v: [0.0, 0.0],
        }
    }

    fn run_of(frames: Vec<Frame>) -> Run {
        Run {
            metrics: crate::run::Table::default(),
            frames,
            events: Vec::new(),
            heard: Vec::new(),
        }
    }

    #[test]
    fn escapes_visits_and_the_leader_fraction_by_hand() {
        let run = run_of(vec![
            Frame {
                t: 0.0,
                robots: vec![pose(0, 1.0, 1.0), pose(1, 2.0, 1.0), pose(2, 9.0, 1.0)],
            },
            Frame {
                t: 1.0,
                robots: vec![pose(0, 1.0, 1.0), pose(1, -1.0, 1.0), pose(2, 5.0, 1.0)],
            },
            Frame {
                t: 2.0,
                robots: vec![pose(0, 1.0, 1.0), pose(2, 3.0, 1.0)],
            },
        ]);
        assert_eq!(escaped(&run, [0.0, 0.0, 10.0, 10.0], 0.0, 2.0), vec![1]);
        assert!(escaped(&run, [0.0, 0.0, 10.0, 10.0], 2.0, f64::INFINITY).is_empty());
        // Robot 2 of the last frame came within 2.5 of (3, 1); robot 0 too.
        assert_eq!(fraction_visited(&run, [3.0, 1.0], 2.5), 1.0);
        assert_eq!(fraction_visited(&run, [9.0, 1.0], 0.5), 0.5);
        // Within 2 m of robot 0: 1/2, then 1/2 (robot 1 at exactly 2 m), then 1/1 of the
        // others; within 1.9 m: 1/2, 0/2, 0/1.
        assert_eq!(min_fraction_near(&run, 0, 2.0, 0.0, 2.0), 0.5);
        assert_eq!(min_fraction_near(&run, 0, 1.9, 0.0, 0.5), 0.5);
        assert_eq!(min_fraction_near(&run, 0, 1.9, 0.0, 2.0), 0.0);
        assert!(min_fraction_near(&run, 7, 2.0, 0.0, 2.0).is_nan(), "absent");
        assert!(max_distance_from(&run, 7).is_nan(), "absent is no distance");
        assert_eq!(max_distance_from(&run, 0), 8.0);
        // The run ended at t = 2: a window to t = 10 has no frames and no value.
        assert!(min_fraction_near(&run, 0, 2.0, 0.0, 10.0).is_nan());
        assert!(escaped(&run, [0.0, 0.0, 10.0, 10.0], 0.0, 10.0).is_empty());
        assert!(run.reached(2.0) && !run.reached(2.5) && run.reached(f64::INFINITY));
        assert!(run.frame_at(1.2).is_some_and(|f| f.t == 1.0) && run.frame_at(3.0).is_none());
        let last = run.frames.last().expect("frame");
        assert_eq!(nearest_distances(last), vec![2.0, 2.0]);
        assert_eq!(within_box(last, [0.0, 0.0, 2.0, 2.0]).robots.len(), 1);
    }

    #[test]
    fn correlation_and_fluctuation_by_hand() {
        let text = "t,a,b,c\n0,1,2,1\n1,2,4,3\n2,3,6,1\n3,4,8,3\n";
        let dir = std::env::temp_dir().join(format!("fluidswarm-stats-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        std::fs::write(dir.join("m.csv"), text).expect("write");
        let table = crate::run::Table::read(&dir.join("m.csv")).expect("read");
        let _ = std::fs::remove_dir_all(&dir);
        let run = Run {
            metrics: table,
            frames: Vec::new(),
            events: Vec::new(),
            heard: Vec::new(),
        };
        assert!((correlation(&run, "a", "b", 0.0, 3.0) - 1.0).abs() < 1e-12);
        assert!(
            correlation(&run, "a", "b", 0.0, 1.0).is_nan(),
            "two samples"
        );
        // c alternates 1, 3 about 2: with a window spanning the run it fluctuates by 1;
        // with a window of one sample it does not at all.
        assert!((fluctuation(&run, "c", 0.0, 3.0, 10.0) - 1.0).abs() < 1e-12);
        assert!(fluctuation(&run, "c", 0.0, 3.0, 0.5).abs() < 1e-12);
        assert_eq!(metric_min(&run, "b", 1.0, 3.0), 4.0);
        // The samples end at t = 3, one second apart: t = 3.5 is still the last sample's,
        // t = 3.6 and a window to t = 50 were never reached.
        assert_eq!(metric_at(&run, "b", 3.5), 8.0);
        assert!(metric_at(&run, "b", 3.6).is_nan());
        assert_eq!(metric_mean(&run, "b", 0.0, 3.0), 5.0);
        for v in [
            metric_mean(&run, "b", 0.0, 50.0),
            metric_max(&run, "b", 0.0, 50.0).0,
            metric_min(&run, "b", 0.0, 50.0),
            correlation(&run, "a", "b", 0.0, 50.0),
            fluctuation(&run, "c", 0.0, 50.0, 10.0),
        ] {
            assert!(v.is_nan(), "{v}");
        }
        assert_eq!(
            metric_max(&run, "b", 0.0, f64::INFINITY).0,
            8.0,
            "to the end"
        );
    }

    #[test]
    fn the_fraction_that_heard_a_robot_by_hand() {
        let mut run = run_of(vec![Frame {
            t: 2.0,
            robots: Vec::new(),
        }]);
        // t = 1: robot 0 reached both others; t = 2: one of two; robot 5 is absent.
        run.heard = vec![
            (1.0, 0, 2),
            (1.0, 1, 1),
            (1.0, 2, 0),
            (2.0, 0, 1),
            (2.0, 1, 0),
            (2.0, 2, 2),
        ];
        assert_eq!(min_fraction_heard(&run, 0, 0.0, 2.0), 0.5);
        assert_eq!(min_fraction_heard(&run, 0, 0.0, 1.5), 1.0);
        assert_eq!(min_fraction_heard(&run, 2, 1.5, 2.0), 1.0);
        assert!(min_fraction_heard(&run, 5, 0.0, 2.0).is_nan(), "absent");
        assert!(
            min_fraction_heard(&run, 0, 0.0, 9.0).is_nan(),
            "never reached"
        );
    }

    #[test]
    fn mean_of_nothing_is_nan() {
        assert!(mean(std::iter::empty()).is_nan());
        assert_eq!(mean([1.0, 2.0, 6.0]), 3.0);
    }
}
