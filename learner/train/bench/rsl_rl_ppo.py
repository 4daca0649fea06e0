"""rsl_rl side of `thermoloco bench ppo --compare-rsl-rl`: one full PPO update of rsl-rl-lib's PPO on CPU
torch with the same networks (actor 64 -> 512 -> 256 -> 128 -> 12, critic 238 -> 512 -> 256 -> 128 -> 1, ELU,
scalar std) and the same batch (envs x steps, 5 epochs x 4 minibatches). Rollouts come from a synthetic
env (random observations), which does not change the cost of the update. Prints one JSON line.

Usage: python rsl_rl_ppo.py --envs 512 [--steps 24] [--threads 2]
"""
import argparse
import json
import time

import torch
from tensordict import TensorDict


class SyntheticEnv:
    def __init__(self, num_envs):
        self.num_envs = num_envs
        self.num_actions = 12
        self.max_episode_length = 1000
        self.episode_length_buf = torch.zeros(num_envs, dtype=torch.long)
        self.device = "cpu"
        self.cfg = {}

    def get_observations(self):
        return TensorDict({"policy": torch.randn(self.num_envs, 64), "critic": torch.randn(self.num_envs, 238)},
                          batch_size=[self.num_envs])

    def step(self, actions):
        return self.get_observations(), torch.randn(self.num_envs), torch.zeros(self.num_envs, dtype=torch.long), {}


def train_cfg(steps):
    hidden = [512, 256, 128]
    return {
        "seed": 1, "num_steps_per_env": steps, "save_interval": 10 ** 9,
        "obs_groups": {"actor": ["policy"], "critic": ["critic"]},
        "algorithm": {"class_name": "rsl_rl.algorithms:PPO", "num_learning_epochs": 5, "num_mini_batches": 4,
                      "clip_param": 0.2, "gamma": 0.99, "lam": 0.95, "value_loss_coef": 1.0, "entropy_coef": 0.01,
                      "learning_rate": 1e-3, "max_grad_norm": 1.0, "use_clipped_value_loss": True,
                      "schedule": "fixed", "desired_kl": 0.01, "optimizer": "adam"},
        "actor": {"class_name": "rsl_rl.models:MLPModel", "hidden_dims": hidden, "activation": "elu",
                  "obs_normalization": False,
                  "distribution_cfg": {"class_name": "rsl_rl.modules:GaussianDistribution", "init_std": 1.0,
                                       "std_type": "scalar"}},
        "critic": {"class_name": "rsl_rl.models:MLPModel", "hidden_dims": hidden, "activation": "elu",
                   "obs_normalization": False},
    }


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--envs", type=int, default=512)
    parser.add_argument("--steps", type=int, default=24)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    from rsl_rl.runners import OnPolicyRunner
    env = SyntheticEnv(args.envs)
    runner = OnPolicyRunner(env, train_cfg(args.steps), log_dir=None, device="cpu")
    times = []
    for _ in range(2):  # the first update warms up; the second is timed
        obs = env.get_observations()
        with torch.inference_mode():
            for _ in range(args.steps):
                actions = runner.alg.act(obs)
                obs, rewards, dones, extras = env.step(actions)
                runner.alg.process_env_step(obs, rewards, dones, extras)
            runner.alg.compute_returns(obs)
        start = time.perf_counter()
        runner.alg.update()
        times.append(time.perf_counter() - start)
    batch = args.envs * args.steps
    print(json.dumps({"batch": batch, "update_seconds": times[-1], "samples_per_s": batch / times[-1],
                      "torch": torch.__version__}))


if __name__ == "__main__":
    main()
