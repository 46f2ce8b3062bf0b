//! Animating hand-made run directories, read back with the `image` crate's GIF decoder
//! (which composites the partial frames as any viewer does).

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use image::codecs::gif::GifDecoder;
use image::{AnimationDecoder, RgbaImage};

use super::*;

/// 10 m × 5 m, walled, a disc at (5, 2.5); a square added at t = 1 s, robot 1 destroyed
/// at t = 1.2 s. dt = 0.1 s.
const SCENARIO: &str = r#"
name = "tiny"
duration = DURATION
dt = 0.1

[world]
bounds = [0.0, 0.0, 10.0, 5.0]
walls = true

[[world.obstacles]]
shape = "circle"
center = [5.0, 2.5]
radius = 0.8

[robots]
count = 2
placement = { kind = "list", points = [[1.0, 1.0], [8.0, 4.0]] }

[[events]]
t = 1.0
action = "add_obstacle"
obstacle = { shape = "polygon", points = [[2.0, 3.5], [3.0, 3.5], [3.0, 4.5], [2.0, 4.5]] }

[[events]]
t = 1.2
action = "destroy"
region = [7.5, 3.5, 8.5, 4.5]
"#;

/// Robot 0 at tick k.
fn robot0(k: u64) -> [f64; 2] {
    [1.0 + k as f64 * 0.1, 1.0]
}
const ROBOT1: [f64; 2] = [8.0, 4.0];
/// Robot 1's last tick in poses.csv (the event's tick; gone from the next row on).
const LAST_OF_1: u64 = 12;

/// A run directory of `last` ticks, recorded to the end.
fn run_dir(tag: &str, last: u64) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fluidswarm-animate-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    let duration = format!("{:.1}", last as f64 * 0.1);
    std::fs::write(
        d.join("scenario.toml"),
        SCENARIO.replace("DURATION", &duration),
    )
    .unwrap();
    let mut poses = String::from("t,id,x,y,vx,vy\n");
    for k in 0..=last {
        // Times as world-sim writes them: tick · dt in floating point.
        let t = k as f64 * 0.1;
        let p = robot0(k);
        poses.push_str(&format!("{t},0,{},{},1,0\n", p[0], p[1]));
        if k <= LAST_OF_1 {
            poses.push_str(&format!("{t},1,{},{},0,0\n", ROBOT1[0], ROBOT1[1]));
        }
    }
    std::fs::write(d.join("poses.csv"), poses).unwrap();
    std::fs::write(
        d.join("events.csv"),
        "t,tick,action,destroyed,detail\n1,10,add_obstacle,,added obstacle 1\n1.2000000000000002,12,destroy,1,destroyed 1 robots\n",
    )
    .unwrap();
    d
}

fn decode(path: &Path) -> Vec<(RgbaImage, u32)> {
    let file = std::io::BufReader::new(std::fs::File::open(path).unwrap());
    GifDecoder::new(file)
        .unwrap()
        .into_frames()
        .collect_frames()
        .unwrap()
        .into_iter()
        .map(|f| {
            let (n, d) = f.delay().numer_denom_ms();
            (f.into_buffer(), n / d)
        })
        .collect()
}

fn layout(opts: &Options) -> Layout {
    Layout::new([0.0, 0.0, 10.0, 5.0], opts.size)
}

/// Whether a pixel of colour `c` lies within `r` px of world point `p`.
fn near(img: &RgbaImage, l: &Layout, p: [f64; 2], r: i64, c: [u8; 3]) -> bool {
    let (x, y) = l.px(p);
    (-r..=r).any(|dy| {
        (-r..=r).any(|dx| {
            let (x, y) = (x + dx, y + dy);
            x >= 0
                && y >= 0
                && (x as u32) < img.width()
                && (y as u32) < img.height()
                && img.get_pixel(x as u32, y as u32).0[..3] == c
        })
    })
}

const OBSTACLE_PX: [u8; 3] = [70, 70, 70];

#[test]
fn one_frame_per_half_second_with_the_robots_where_they_were() {
    let d = run_dir("frames", 20);
    let opts = Options {
        size: 480,
        ..Options::default()
    };
    let a = animate(&d, &opts).unwrap();
    assert_eq!(a.path, d.join("animation.gif"));
    // 2 s at 0.5 s a frame: t = 0, 0.5, 1, 1.5, 2.
    assert_eq!(a.frames, 5);
    let l = layout(&opts);
    // 468 px for 10 m inside 6 px margins, 234 px for 5 m under the 22 px caption.
    assert_eq!((a.width, a.height), (480, 268));
    assert_eq!((l.width, l.height), (480, 268));
    assert_eq!(a.bytes, std::fs::metadata(&a.path).unwrap().len());
    assert!(!d.join("animation.gif.part").exists());

    let frames = decode(&a.path);
    assert_eq!(frames.len(), 5);
    for (img, _) in &frames {
        assert_eq!(img.dimensions(), (480, 268));
    }
    // 10 frames a second; the last one held for 2 s.
    let delays: Vec<u32> = frames.iter().map(|f| f.1).collect();
    assert_eq!(delays, [100, 100, 100, 100, 2000]);

    for (i, (img, _)) in frames.iter().enumerate() {
        let k = i as u64 * 5;
        assert!(
            near(img, &l, robot0(k), 1, ROBOT),
            "frame {i}: robot 0 at {:?}",
            robot0(k)
        );
        // Its trail (3 s) reaches back to where it started, fading.
        if i > 0 {
            let behind = robot0(k.saturating_sub(3));
            assert!(
                TRAIL.iter().any(|c| near(img, &l, behind, 1, *c)),
                "frame {i}: no trail behind robot 0"
            );
        }
        // Robot 1 is there until the event destroys it; then a cross marks the spot.
        let alive = k <= LAST_OF_1;
        assert_eq!(near(img, &l, ROBOT1, 1, ROBOT), alive, "frame {i}: robot 1");
        assert_eq!(near(img, &l, ROBOT1, 4, WRECK), !alive, "frame {i}: cross");
        // The square added at t = 1 s shows from then on; the disc always.
        assert!(near(img, &l, [5.0, 2.5], 0, OBSTACLE_PX), "frame {i}: disc");
        assert_eq!(
            near(img, &l, [2.5, 4.0], 0, OBSTACLE_PX),
            k > 10,
            "frame {i}: added square"
        );
        // Walls: the black frame just outside the map.
        assert_eq!(img.get_pixel(l.x0 - 1, l.y0 + 10).0[..3], [0, 0, 0]);
        // The caption is drawn: dark pixels in the strip above the map.
        let dark = (0..l.width)
            .flat_map(|x| (0..l.y0 - 2).map(move |y| (x, y)))
            .filter(|&(x, y)| img.get_pixel(x, y).0[0] < 100)
            .count();
        assert!(dark > 50, "frame {i}: no caption ({dark} dark pixels)");
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_run_ending_between_frames_gets_a_last_frame_and_options_change_the_count() {
    let d = run_dir("ragged", 22);
    let a = animate(&d, &Options::default()).unwrap();
    // t = 0, 0.5, 1, 1.5, 2 and the end at 2.2.
    assert_eq!(a.frames, 6);
    let frames = decode(&a.path);
    assert_eq!(frames.len(), 6);
    let l = layout(&Options::default());
    assert!(near(&frames[5].0, &l, robot0(22), 1, ROBOT));
    // Default size: 560 px on the long side.
    assert_eq!(a.width, 560);

    let out = d.join("sub/fast.gif");
    let b = animate(
        &d,
        &Options {
            every: 0.2,
            fps: 25.0,
            size: 200,
            trail: 0.0,
            out: Some(out.clone()),
        },
    )
    .unwrap();
    // Every other tick from 0 to 22.
    assert_eq!(b.frames, 12);
    assert_eq!(b.path, out);
    assert_eq!(b.width, 200);
    let frames = decode(&out);
    assert_eq!(frames.len(), 12);
    assert_eq!(frames[0].1, 40, "25 frames a second");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_gap_in_the_record_repeats_the_last_state() {
    let d = run_dir("gap", 20);
    let text = std::fs::read_to_string(d.join("poses.csv")).unwrap();
    // Drop ticks 6..=13 (a world-sim that was down).
    let kept: Vec<&str> = text
        .lines()
        .filter(|l| {
            let t: f64 = l.split(',').next().unwrap().parse().unwrap_or(-1.0);
            !(0.55..1.35).contains(&t)
        })
        .collect();
    std::fs::write(d.join("poses.csv"), kept.join("\n")).unwrap();
    let a = animate(&d, &Options::default()).unwrap();
    assert_eq!(a.frames, 5);
    let frames = decode(&a.path);
    let l = layout(&Options::default());
    // t = 1.0 falls in the gap: robot 0 still where tick 5 left it.
    assert!(near(&frames[2].0, &l, robot0(5), 1, ROBOT));
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_bad_run_directory_is_an_error_naming_the_file_and_line() {
    let d = run_dir("bad", 20);
    let err = |d: &Path| animate(d, &Options::default()).unwrap_err().to_string();

    std::fs::remove_file(d.join("poses.csv")).unwrap();
    let e = err(&d);
    assert!(
        e.contains(&d.join("poses.csv").display().to_string()),
        "{e}"
    );

    std::fs::write(
        d.join("poses.csv"),
        "t,id,x,y,vx,vy\n0,0,1,1,0,0\n0.1,0,1.1,oops,0,0\n",
    )
    .unwrap();
    let e = err(&d);
    assert!(
        e.contains(&format!("{} line 3", d.join("poses.csv").display())) && e.contains("oops"),
        "{e}"
    );
    // Nothing half-written is left behind.
    assert!(!d.join("animation.gif").exists());
    assert!(!d.join("animation.gif.part").exists());

    std::fs::write(d.join("poses.csv"), "t,id,x,y,vx,vy\n").unwrap();
    assert!(err(&d).contains("no poses recorded"));

    std::fs::write(d.join("scenario.toml"), "duration = \n").unwrap();
    let e = err(&d);
    assert!(e.contains("scenario.toml"), "{e}");
    std::fs::remove_file(d.join("scenario.toml")).unwrap();
    let e = err(&d);
    assert!(e.contains("scenario.toml"), "{e}");

    let e = err(&d.join("nowhere"));
    assert!(e.contains("is not a run directory"), "{e}");

    let e = animate(
        &d,
        &Options {
            fps: 0.0,
            ..Options::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("--fps"), "{e}");
    let _ = std::fs::remove_dir_all(&d);
}
