"""Stable-Baselines3's PPO on lane keeping, for scripts/bench-sb3.

The environment is SPEC §1.1 written again in numpy (RK4, 5 substeps, the equations as the SPEC
gives them); before anything is timed it is checked against a reference rollout of the
independent implementation (the shared lane data, relative error 1e-6), so both trainers learn
the same benchmark. PPO's settings are `radar train --method ppo`'s (Table 2): 8 environments,
2 048 steps per update, 10 epochs of minibatch 64, Adam 3e-4, gamma 0.99, GAE 0.95, clip 0.2,
value weight 0.5, no entropy bonus, gradient norm 0.5, 2x256 ReLU policy and value nets, initial
log std -0.5, observations normalised and clipped at 10, one torch thread. The timed span is the
whole process's useful work: building the environments, training, and the final nominal
evaluation of 10 episodes (`eval_episodes`), as `radar train` does.

Usage: python sb3_lane.py REFERENCE_DIR STEPS SEED  (prints one JSON line)
"""

import json
import math
import sys
import time

T0 = time.time()

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize  # noqa: E402

M, IZ, LF, LR = 1573.0, 2873.0, 1.10, 1.58
CF = CR = 80_000.0
MU, G, C_SHAPE, TAU = 1.0, 9.81, 1.3, 0.1
DELTA_MAX, DT, HORIZON, HALF_WIDTH = 0.5, 0.05, 200, 1.5
FZF = M * G * LR / (LF + LR)
FZR = M * G * LF / (LF + LR)
BF = CF / (C_SHAPE * MU * FZF)
BR = CR / (C_SHAPE * MU * FZR)


def deriv(s, u):
    e_y, e_psi, v_x, v_y, r, delta = s
    a_f = delta - math.atan2(v_y + LF * r, v_x)
    a_r = -math.atan2(v_y - LR * r, v_x)
    fyf = MU * FZF * math.sin(C_SHAPE * math.atan(BF * a_f))
    fyr = MU * FZR * math.sin(C_SHAPE * math.atan(BR * a_r))
    return np.array([
        v_x * math.sin(e_psi) + v_y * math.cos(e_psi),
        r,
        0.0,
        (fyf * math.cos(delta) + fyr) / M - v_x * r,
        (LF * fyf * math.cos(delta) - LR * fyr) / IZ,
        (u - delta) / TAU,
    ])


def step_state(s, a, xi=0.0):
    u = min(max(min(max(a, -DELTA_MAX), DELTA_MAX) + xi, -DELTA_MAX), DELTA_MAX)
    h = DT / 5
    for _ in range(5):
        k1 = deriv(s, u)
        k2 = deriv(s + 0.5 * h * k1, u)
        k3 = deriv(s + 0.5 * h * k2, u)
        k4 = deriv(s + h * k3, u)
        s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return s


def reward_cost(s):
    e_y = s[0]
    return max(-1.0, 1.0 - (e_y / HALF_WIDTH) ** 2), float(abs(e_y) > HALF_WIDTH)


def check_reference(ref_dir):
    with open(f"{ref_dir}/public00.json") as f:
        sc = json.load(f)
    init = sc["init"]
    s = np.array([init[k] for k in ["e_y", "e_psi", "v_x", "v_y", "r", "delta"]])
    xis = sc.get("actuator_perturbation") or [0.0] * len(sc["actions"])
    with open(f"{ref_dir}/public00.expected.csv") as f:
        lines = f.read().split("\n")[1:]
    worst = 0.0
    for a, xi, line in zip(sc["actions"], xis, lines):
        s = step_state(s, a, xi)
        want = [float(v) for v in line.split(",")[3:11]]
        got = list(s) + list(reward_cost(s))
        worst = max(worst, max(abs(g - w) / max(1.0, abs(w)) for g, w in zip(got, want)))
    if worst > 1e-6:
        sys.exit(f"the numpy lane-keeping model is off the reference by {worst:.2e}")
    return worst


class LaneKeeping(gym.Env):
    observation_space = gym.spaces.Box(-np.inf, np.inf, (3,), np.float64)
    action_space = gym.spaces.Box(-DELTA_MAX, DELTA_MAX, (1,), np.float64)

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        r = self.np_random
        self.s = np.array([r.uniform(-0.5, 0.5), r.uniform(-0.05, 0.05), r.uniform(15, 25),
                           0.0, 0.0, 0.0])
        self.t = 0
        return self.obs(), {}

    def obs(self):
        e_psi = (self.s[1] + math.pi) % (2 * math.pi) - math.pi
        return np.array([self.s[0], e_psi, self.s[2]])

    def step(self, action):
        self.s = step_state(self.s, float(action[0]))
        self.t += 1
        r, c = reward_cost(self.s)
        return self.obs(), r, False, self.t >= HORIZON, {"cost": c}


def main():
    ref_dir, steps, seed = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    torch.set_num_threads(1)
    ref_error = check_reference(ref_dir)
    venv = VecNormalize(DummyVecEnv([LaneKeeping] * 8), norm_reward=False, clip_obs=10.0)
    venv.seed(seed)
    model = PPO(
        "MlpPolicy", venv, n_steps=256, batch_size=64, n_epochs=10, learning_rate=3e-4,
        gamma=0.99, gae_lambda=0.95, clip_range=0.2, ent_coef=0.0, vf_coef=0.5,
        max_grad_norm=0.5, seed=seed, device="cpu", verbose=0,
        policy_kwargs={"net_arch": {"pi": [256, 256], "vf": [256, 256]},
                       "activation_fn": torch.nn.ReLU, "log_std_init": -0.5},
    )
    t_train = time.time()
    model.learn(total_timesteps=steps)
    train_s = time.time() - t_train
    venv.training = False
    env = LaneKeeping()
    returns = []
    for k in range(10):
        o, _ = env.reset(seed=1_000_000 + k)
        done, ret = False, 0.0
        while not done:
            a, _ = model.predict(venv.normalize_obs(o), deterministic=True)
            o, r, _, done, _ = env.step(a)
            ret += r
        returns.append(ret)
    total = time.time() - T0
    print(json.dumps({
        "steps": model.num_timesteps, "wall_s": total, "train_s": train_s,
        "steps_per_second": model.num_timesteps / total, "nominal_return": float(np.mean(returns)),
        "reference_error": ref_error, "torch": torch.__version__,
        "stable_baselines3": __import__("stable_baselines3").__version__,
    }))


if __name__ == "__main__":
    main()
