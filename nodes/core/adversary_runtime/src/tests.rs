use std::path::PathBuf;

use radar_envs::{AnyEnv, Env};
use radar_policy_runtime::{Tensor, TensorMap, safetensors_bytes};

use super::*;

fn lane() -> AnyEnv {
    AnyEnv::with_defaults(EnvKind::LaneKeeping)
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("radar-adv-rt-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn meta_json(
    spec: &EnvSpec,
    kind: &str,
    hidden: usize,
    layers: usize,
    corr_len: usize,
) -> serde_json::Value {
    let dim = spec.state_dim + 2 * spec.act_dim;
    serde_json::json!({
        "format": FORMAT, "kind": kind, "env": "lane_keeping", "target": "actuator",
        "norm": "box", "epsilon": 0.1, "corr_len": corr_len, "kappa": 1.0,
        "state_dim": spec.state_dim, "act_dim": spec.act_dim, "xi_dim": spec.act_dim,
        "hidden": hidden, "layers": layers,
        "input_norm": {"count": 0, "mean": vec![0.0; dim], "m2": vec![0.0; dim], "clip": 10.0, "eps": 1e-8},
        "steps": 0
    })
}

/// Tensors of an adversary; `fill(name, index)` gives each value.
fn tensors(
    spec: &EnvSpec,
    kind: &str,
    h: usize,
    layers: usize,
    fill: impl Fn(&str, usize) -> f32,
) -> TensorMap {
    let ind = spec.state_dim + 2 * spec.act_dim;
    let xi = spec.act_dim;
    let mut shapes: Vec<(String, Vec<usize>)> = Vec::new();
    for l in 0..layers {
        let i = if l == 0 { ind } else { h };
        if kind == "lstm" {
            shapes.push((format!("adv.lstm.{l}.w_ih"), vec![4 * h, i]));
            shapes.push((format!("adv.lstm.{l}.w_hh"), vec![4 * h, h]));
            shapes.push((format!("adv.lstm.{l}.b_ih"), vec![4 * h]));
            shapes.push((format!("adv.lstm.{l}.b_hh"), vec![4 * h]));
        } else {
            for p in ["pi", "v"] {
                shapes.push((format!("adv.{p}.{}.weight", 2 * l), vec![h, i]));
                shapes.push((format!("adv.{p}.{}.bias", 2 * l), vec![h]));
            }
        }
    }
    shapes.push(("adv.pi.mean.weight".into(), vec![xi, h]));
    shapes.push(("adv.pi.mean.bias".into(), vec![xi]));
    shapes.push(("adv.pi.log_std".into(), vec![xi]));
    shapes.push(("adv.v.out.weight".into(), vec![1, h]));
    shapes.push(("adv.v.out.bias".into(), vec![1]));
    let mut t = TensorMap::new();
    for (name, shape) in shapes {
        let n = shape.iter().product();
        let data = (0..n).map(|k| fill(&name, k)).collect();
        t.insert(name, Tensor::new(shape, data).unwrap());
    }
    t
}

fn pseudo(name: &str, k: usize) -> f32 {
    let s: usize = name.bytes().map(usize::from).sum();
    (((s * 31 + k * 17) % 101) as f32 / 101.0 - 0.5) * 0.6
}

fn write(dir: &Path, meta: &serde_json::Value, t: &TensorMap) {
    std::fs::write(dir.join(JSON_FILE), serde_json::to_vec(meta).unwrap()).unwrap();
    std::fs::write(dir.join(WEIGHTS_FILE), safetensors_bytes(t).unwrap()).unwrap();
}

#[test]
fn lstm_gate_order_is_i_f_g_o() {
    // Zero weights, distinct gate biases: c1 = σ(b_i)·tanh(b_g), h1 = σ(b_o)·tanh(c1),
    // mean = tanh(w·h1 + b); the forget gate acts on c from the second decision on.
    let env = lane();
    let spec = env.spec();
    let dir = tmp("gates");
    let biases = [0.3f32, -0.2, 0.7, 1.1];
    let t = tensors(spec, "lstm", 1, 1, |name, k| match name {
        "adv.lstm.0.b_ih" => biases[k],
        "adv.pi.mean.weight" => 1.5,
        "adv.pi.mean.bias" => 0.1,
        _ => 0.0,
    });
    write(&dir, &meta_json(spec, "lstm", 1, 1, 1), &t);
    let adv = LearnedAdversary::load(&dir, spec).unwrap();
    let mut st = AdversaryState::new(&adv, false, 0);
    let b = biases.map(f64::from);
    let (i, f, g, o) = (sigmoid(b[0]), sigmoid(b[1]), b[2].tanh(), sigmoid(b[3]));
    let c1 = i * g;
    let h1 = o * c1.tanh();
    let c2 = f * c1 + i * g;
    let h2 = o * c2.tanh();
    let state = vec![0.0; spec.state_dim];
    for h in [h1, h2] {
        let xi = st.perturbation(&adv, &state, &[0.0]).unwrap();
        let want = 0.1 * (1.5 * h + 0.1).tanh();
        assert!((xi[0] - want).abs() < 1e-6, "{} vs {want}", xi[0]);
        st.record_action(&adv, &[0.0]);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn holds_for_the_correlation_length_and_stays_feasible() {
    let env = lane();
    let spec = env.spec();
    for kind in ["lstm", "mlp"] {
        let dir = tmp(&format!("hold-{kind}"));
        write(
            &dir,
            &meta_json(spec, kind, 8, 2, 4),
            &tensors(spec, kind, 8, 2, pseudo),
        );
        let adv = LearnedAdversary::load(&dir, spec).unwrap();
        assert_eq!(adv.meta().kind.as_str(), kind);
        let mut st = AdversaryState::new(&adv, true, 3);
        let mut xs = Vec::new();
        for t in 0..12 {
            let state: Vec<f64> = (0..spec.state_dim).map(|k| (t * k) as f64 * 0.1).collect();
            let xi = st.perturbation(&adv, &state, &[0.0]).unwrap();
            assert!(adv.feasible_set().contains(&[0.0], &xi, 1e-12), "{xi:?}");
            xs.push(xi[0]);
            st.record_action(&adv, &[0.05 * t as f64]);
        }
        for c in xs.chunks(4) {
            assert!(c.iter().all(|&x| x == c[0]), "{kind}: {c:?}");
        }
        assert_ne!(xs[0], xs[4], "{kind}");
        // Seeded: the same stream again, a reset restarts the episode but not the stream.
        let mut again = AdversaryState::new(&adv, true, 3);
        let x0 = again
            .perturbation(&adv, &vec![0.0; spec.state_dim], &[0.0])
            .unwrap();
        assert_eq!(x0[0], xs[0]);
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[test]
fn random_adversaries_load_for_both_kinds_and_targets() {
    for kind in [LearnedKind::Lstm, LearnedKind::Mlp] {
        for target in [Target::Sensor, Target::Actuator] {
            let env = AnyEnv::with_defaults(EnvKind::VoltageControl);
            let dir = tmp(&format!("random-{}-{target}", kind.as_str()));
            write_random(&dir, env.spec(), kind, target, 16, 2, 2, 5).unwrap();
            let adv = LearnedAdversary::load(&dir, env.spec()).unwrap();
            assert_eq!((adv.meta().kind, adv.meta().target), (kind, target));
            let lane = lane();
            let e = LearnedAdversary::load(&dir, lane.spec())
                .unwrap_err()
                .to_string();
            assert!(e.contains("env = voltage_control"), "{e}");
            let _ = std::fs::remove_dir_all(&dir);
        }
    }
}

#[test]
fn bad_files_are_named_errors() {
    let env = lane();
    let spec = env.spec();
    let dir = tmp("bad");
    let good = tensors(spec, "lstm", 4, 2, pseudo);
    let meta = meta_json(spec, "lstm", 4, 2, 1);
    let err = |dir: &Path| LearnedAdversary::load(dir, spec).unwrap_err().to_string();
    // Missing.
    let e = err(&dir);
    assert!(e.contains(JSON_FILE), "{e}");
    // Foreign JSON.
    std::fs::write(dir.join(JSON_FILE), b"{\"format\": \"radar-policy-v1\"}").unwrap();
    let e = err(&dir);
    assert!(
        e.contains(JSON_FILE) && e.contains("not a radar-adversary-v1"),
        "{e}"
    );
    // Wrong format tag, wrong benchmark, wrong sizes, bad normaliser.
    for (field, value, needle) in [
        (
            "format",
            serde_json::json!("radar-adversary-v0"),
            "format = `radar-adversary-v0`",
        ),
        (
            "env",
            serde_json::json!("voltage_control"),
            "env = voltage_control",
        ),
        ("state_dim", serde_json::json!(99), "state_dim = 99"),
        ("kind", serde_json::json!("none"), "kind = none"),
        ("corr_len", serde_json::json!(0), "corr_len = 0"),
        ("epsilon", serde_json::json!(-1.0), "epsilon = -1"),
    ] {
        let mut m = meta.clone();
        m[field] = value;
        write(&dir, &m, &good);
        let e = err(&dir);
        assert!(e.contains(JSON_FILE) && e.contains(needle), "{field}: {e}");
    }
    let mut m = meta.clone();
    m["input_norm"]["clip"] = serde_json::json!(0.0);
    write(&dir, &m, &good);
    assert!(err(&dir).contains("input_norm.clip = 0"));
    // Truncated and garbled weights.
    write(&dir, &meta, &good);
    let bytes = std::fs::read(dir.join(WEIGHTS_FILE)).unwrap();
    for cut in [3, 40, bytes.len() - 5] {
        std::fs::write(dir.join(WEIGHTS_FILE), &bytes[..cut]).unwrap();
        let e = err(&dir);
        assert!(
            e.contains(WEIGHTS_FILE) && e.contains("not a valid safetensors"),
            "{cut}: {e}"
        );
    }
    // Wrong shape, missing and extra tensors, non-finite values.
    let mut t = good.clone();
    t.insert(
        "adv.lstm.1.w_hh".into(),
        Tensor::new(vec![16, 3], vec![0.0; 48]).unwrap(),
    );
    write(&dir, &meta, &t);
    let e = err(&dir);
    assert!(
        e.contains("adv.lstm.1.w_hh") && e.contains("[16, 3]") && e.contains("[16, 4]"),
        "{e}"
    );
    let mut t = good.clone();
    t.remove("adv.pi.log_std");
    write(&dir, &meta, &t);
    assert!(err(&dir).contains("lacks tensor adv.pi.log_std"));
    let mut t = good.clone();
    t.insert("adv.lstm.2.w_ih".into(), Tensor::vector(vec![0.0]));
    write(&dir, &meta, &t);
    assert!(err(&dir).contains("unexpected tensor adv.lstm.2.w_ih"));
    let mut t = good.clone();
    t.insert("adv.pi.mean.bias".into(), Tensor::vector(vec![f32::NAN]));
    write(&dir, &meta, &t);
    assert!(err(&dir).contains("adv.pi.mean.bias[0] = NaN"));
    // An mlp file read as lstm.
    let mut m = meta.clone();
    m["kind"] = serde_json::json!("mlp");
    write(&dir, &m, &good);
    assert!(err(&dir).contains("lacks tensor adv.pi.0.weight"));
    // Wrong input sizes at run time.
    write(&dir, &meta, &good);
    let adv = LearnedAdversary::load(&dir, spec).unwrap();
    let mut st = AdversaryState::new(&adv, false, 0);
    assert!(st.perturbation(&adv, &[0.0], &[0.0]).is_err());
    let _ = std::fs::remove_dir_all(&dir);
}
