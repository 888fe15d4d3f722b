//! Single-core environment throughput (issue targets: lane keeping ≥ 250 000 steps/s,
//! voltage control ≥ 50 000 steps/s with warm-started power flows).

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use radar_envs::grid::{GridParams, VoltageControl};
use radar_envs::lane::{LaneKeeping, LaneParams};
use radar_envs::{Env, EnvRng, VecEnv};
use rand::SeedableRng;

const STEPS: u64 = 1000;

fn run<E: Env>(env: &mut E, rng: &mut EnvRng, action: &[f64], xi: &[f64], obs: &mut [f64]) {
    for _ in 0..STEPS {
        let info = env.step(action, Some(xi)).expect("finite action");
        env.observe(None, obs);
        if info.truncated {
            env.reset(rng);
        }
    }
}

fn bench_envs(c: &mut Criterion) {
    let mut g = c.benchmark_group("env/step");
    g.throughput(Throughput::Elements(STEPS));
    let mut rng = EnvRng::seed_from_u64(0);
    let mut lane = LaneKeeping::new(LaneParams::default());
    lane.reset(&mut rng);
    let mut obs = [0.0; 3];
    g.bench_function("lane_keeping", |b| {
        b.iter(|| run(&mut lane, &mut rng, black_box(&[0.02]), &[0.05], &mut obs))
    });
    let mut grid = VoltageControl::new(GridParams::default());
    grid.reset(&mut rng);
    let mut obs = [0.0; 18];
    let a = [1.03, 1.02, 1.02, 1.02, 1.03, 1.04];
    g.bench_function("voltage_control", |b| {
        b.iter(|| run(&mut grid, &mut rng, black_box(&a), &[0.0; 6], &mut obs))
    });
    g.finish();

    let mut g = c.benchmark_group("env/vec_step");
    for n in [8usize, 64] {
        g.throughput(Throughput::Elements(n as u64 * 100));
        let mut v = VecEnv::new(n, 1, |_| LaneKeeping::new(LaneParams::default()));
        v.reset();
        let actions = vec![0.01; n];
        g.bench_with_input(BenchmarkId::new("lane_keeping", n), &n, |b, _| {
            b.iter(|| {
                for _ in 0..100 {
                    black_box(v.step(&actions, None).expect("finite"));
                }
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench_envs);
criterion_main!(benches);
