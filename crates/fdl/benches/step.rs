//! One control step of each model with 6, 10 and 30 neighbours (issue: step time at 10).

use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion};
use fluidswarm_fdl::{FlowVars, FluidParams, Model, Neighbor, ObstaclePoint, Strain, TickInput};
use nalgebra::Vector2;

/// `n` neighbours on rings inside R_c, some inside R_d, with plausible broadcast values.
fn neighbourhood(n: usize) -> Vec<Neighbor> {
    (0..n)
        .map(|i| {
            let a = i as f64 * 2.399_963; // golden angle: an irregular but fixed layout
            let r = 0.4 + 1.8 * ((i as f64 + 0.5) / n as f64);
            Neighbor {
                id: i as u32,
                rel_pos: Vector2::new(r * a.cos(), r * a.sin()),
                rel_vel: Vector2::new(0.1 * a.sin(), -0.1 * a.cos()),
                flow: FlowVars {
                    density: 0.3 + 0.01 * i as f64,
                    pressure: 1.5,
                    strain: Strain {
                        xx: 0.01,
                        xy: -0.02,
                        yy: 0.03,
                    },
                    temperature: 1.0,
                },
                mass: 1.0,
                viscosity: 0.1,
                smoothing_length: 0.8,
            }
        })
        .collect()
}

fn bench_step(c: &mut Criterion) {
    let obstacles: Vec<ObstaclePoint> = (0..9)
        .map(|i| ObstaclePoint {
            range: 0.5 + 0.01 * i as f64,
            bearing: -1.2 + 0.05 * i as f64,
        })
        .collect();
    let mut group = c.benchmark_group("step");
    for model in [Model::Sph, Model::Circular] {
        let params = FluidParams {
            model,
            viscosity: 0.1,
            flow: fluidswarm_fdl::FlowMode::Both,
            ..Default::default()
        };
        for n in [6usize, 10, 30] {
            let neighbors = neighbourhood(n);
            let input = TickInput {
                velocity: Vector2::new(0.3, -0.1),
                neighbors: &neighbors,
                obstacles: &obstacles,
                body_force: Vector2::new(1.0, 0.0),
            };
            group.bench_with_input(
                BenchmarkId::new(format!("{model:?}"), n),
                &input,
                |b, input| b.iter(|| fluidswarm_fdl::step(black_box(&params), black_box(input))),
            );
        }
    }
    group.finish();
}

criterion_group!(benches, bench_step);
criterion_main!(benches);
