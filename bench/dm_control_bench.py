#!/usr/bin/env python3
"""The dm_control side of bench/compare_dm_control.sh (bench only; never part of the product).

Measures, with dm_control on MuJoCo (1.0.7 / 2.2.2 when the script's venv has them), the same
figures as `dmc bench --json`: raw mj_step/s per model, 84x84 render frames/s per look, state-env
control steps/s and pixel-env agent steps/s (action repeat 2 + one frame). Medians of timed chunks.
Prints one JSON object.
"""
import argparse
import json
import os
import statistics
import time

os.environ.setdefault("MUJOCO_GL", "osmesa")

import numpy as np  # noqa: E402
from dm_control import suite  # noqa: E402
from dm_control.mujoco.wrapper.mjbindings import mjlib  # noqa: E402

RENDER_TASKS = ["cartpole_swingup", "walker_walk", "cheetah_run", "reacher_easy"]


def rate(seconds, chunks, op):
    op()
    rates = []
    for _ in range(chunks):
        start = time.perf_counter()
        n = 0
        while time.perf_counter() - start < seconds:
            n += op()
        rates.append(n / (time.perf_counter() - start))
    return statistics.median(rates)


def split(name):
    for domain in ["ball_in_cup", "cartpole", "cheetah", "walker", "reacher", "finger", "pendulum", "acrobot",
                   "hopper", "humanoid", "quadruped", "fish", "swimmer", "manipulator"]:
        if name.startswith(domain + "_"):
            return domain, name[len(domain) + 1:]
    raise ValueError(name)


def load(name):
    domain, task = split(name)
    return suite.load(domain, task, task_kwargs={"random": 0})


def camera(name):
    return 2 if name.startswith("quadruped") else 0


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--tasks", default="cartpole_swingup,walker_walk,cheetah_run,reacher_easy")
    p.add_argument("--seconds", type=float, default=0.4)
    p.add_argument("--chunks", type=int, default=5)
    a = p.parse_args()
    tasks = a.tasks.split(",")
    import importlib.metadata
    import mujoco
    out = {"dm_control": importlib.metadata.version("dm-control"), "mujoco": mujoco.__version__}
    rng = np.random.RandomState(0)

    physics_rows, state_rows, render_rows, pixel_rows = [], [], [], []
    for name in tasks:
        env = load(name)
        physics = env.physics
        m, d = physics.model.ptr, physics.data.ptr

        def raw():
            for _ in range(200):
                physics.data.ctrl[:] = 2 * rng.random_sample(physics.model.nu) - 1
                mjlib.mj_step(m, d)
            return 200
        physics.reset()
        physics_rows.append({"task": name, "mj_step_per_s": rate(a.seconds, a.chunks, raw)})

        spec = env.action_spec()
        env.reset()

        def state():
            for _ in range(50):
                ts = env.step(rng.uniform(spec.minimum, spec.maximum))
                if ts.last():
                    env.reset()
            return 50
        state_rows.append({"task": name, "env_steps_per_s": rate(a.seconds, a.chunks, state)})

        if name in RENDER_TASKS:
            cam = camera(name)
            env.reset()
            row = {"task": name}
            prow = {"task": name}
            for look in ["default", "no_shadows"]:
                castshadow = physics.model.light_castshadow.copy()
                if look == "no_shadows":
                    physics.model.light_castshadow[:] = 0
                row[look + "_fps"] = rate(a.seconds, a.chunks,
                                          lambda: (physics.render(84, 84, camera_id=cam), 1)[1])

                def pixel_step():
                    action = np.full(spec.shape, 0.1)
                    for _ in range(2):
                        ts = env.step(action)
                        if ts.last():
                            env.reset()
                    physics.render(84, 84, camera_id=cam)
                    return 1
                prow[look + "_fps_1"] = rate(a.seconds, a.chunks, pixel_step)
                physics.model.light_castshadow[:] = castshadow
            render_rows.append(row)
            pixel_rows.append(prow)
    out.update(physics=physics_rows, state=state_rows, render=render_rows, pixels=pixel_rows)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
