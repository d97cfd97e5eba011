#!/usr/bin/env python3
"""Prints the comparison table of compare_dm_control.sh: ours vs dm_control, with ratios."""
import json
import sys

ours, theirs = json.loads(sys.argv[1]), json.loads(sys.argv[2])


def by_task(rows, key="task"):
    return {r[key]: r for r in rows}


print(f"ours: MuJoCo {ours['mujoco']} (Rust, d3rq)   dm_control: {theirs.get('dm_control')} on MuJoCo {theirs.get('mujoco')}")
print("\n| task | figure | d3rq | dm_control | ratio |\n|---|---|---|---|---|")
o_state, t_state = by_task(ours["state"]), by_task(theirs["state"])
o_phys = {r["model"]: r for r in ours["physics"]}
o_render, t_render = by_task(ours["render"]), by_task(theirs["render"])
o_pix, t_pix = by_task(ours["pixels"]), by_task(theirs["pixels"])
for task, t in t_state.items():
    o = o_state.get(task)
    if o:
        print(f"| {task} | state env steps/s | {o['env_steps_per_s']:.0f} | {t['env_steps_per_s']:.0f} | {o['env_steps_per_s'] / t['env_steps_per_s']:.1f}x |")
for r in theirs["physics"]:
    task = r["task"]
    model = next((m for m in o_phys if m.startswith(task.split("_")[0])), None)
    if model:
        o = o_phys[model]["mj_step_per_s"]
        print(f"| {task} | mj_step/s (raw; Python loop for dm_control) | {o:.0f} | {r['mj_step_per_s']:.0f} | {o / r['mj_step_per_s']:.1f}x |")
for task, t in t_render.items():
    o = o_render.get(task)
    if o:
        for look in ["default", "no_shadows"]:
            print(f"| {task} | render 84x84 fps, {look} | {o[look + '_fps']:.0f} | {t[look + '_fps']:.0f} | {o[look + '_fps'] / t[look + '_fps']:.1f}x |")
        print(f"| {task} | render 84x84 fps, fast look (ours only) | {o['fast_fps']:.0f} | - | - |")
for task, t in t_pix.items():
    o = o_pix.get(task)
    if o:
        for look in ["default", "no_shadows"]:
            ov, tv = o[look + "_fps_1"], t[look + "_fps_1"]
            print(f"| {task} | pixel env steps/s (repeat 2 + frame), {look} | {ov:.0f} | {tv:.0f} | {ov / tv:.1f}x |")
        print(f"| {task} | pixel env steps/s, fast look (ours only), 1 / N workers | {o['fast_fps_1']:.0f} / {o['fast_fps_n']:.0f} | - | - |")
