//! Time of one adversary decision (2 × 128 LSTM, and the 2 × 128 MLP) on the pure-Rust
//! runtime: `cargo bench -p radar-adversary-runtime`.

#![allow(
    clippy::unwrap_used,
    reason = "benchmark setup: a failed unwrap is a failed run"
)]

use criterion::{Criterion, criterion_group, criterion_main};
use radar_adversary_runtime::{AdversaryState, LearnedAdversary, LearnedKind, write_random};
use radar_attacks::Target;
use radar_envs::{AnyEnv, Env, EnvKind};

fn bench(c: &mut Criterion) {
    for (env_kind, target) in [
        (EnvKind::LaneKeeping, Target::Actuator),
        (EnvKind::VoltageControl, Target::Sensor),
    ] {
        let env = AnyEnv::with_defaults(env_kind);
        let spec = env.spec().clone();
        for kind in [LearnedKind::Lstm, LearnedKind::Mlp] {
            let dir = std::env::temp_dir().join(format!(
                "radar-adv-bench-{}-{}-{}",
                std::process::id(),
                env_kind.as_str(),
                kind.as_str()
            ));
            write_random(&dir, &spec, kind, target, 128, 2, 1, 0).unwrap();
            let adv = LearnedAdversary::load(&dir, &spec).unwrap();
            let mut st = AdversaryState::new(&adv, false, 0);
            let state = vec![0.1; spec.state_dim];
            let nominal = vec![0.0; adv.meta().xi_dim];
            let action = vec![0.0; spec.act_dim];
            c.bench_function(
                &format!("{} {} decision", env_kind.as_str(), kind.as_str()),
                |b| {
                    b.iter(|| {
                        let xi = st.perturbation(&adv, &state, &nominal).unwrap();
                        st.record_action(&adv, &action);
                        xi
                    })
                },
            );
            let _ = std::fs::remove_dir_all(&dir);
        }
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
