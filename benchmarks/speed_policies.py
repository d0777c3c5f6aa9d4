"""The compiled model-free policies against their Python loop: one ``act`` for many robots.

For each named policy (``aci``, ``aci_robust``, ``aci_rot``, ``admittance``), ``n_slots``
slots act on a stream of varied observations: once through one
:meth:`~cocarry_env.loop.builtin_policies.BuiltinPolicies.act` call per step, once through
the Python policies' loop (``policy.act(obs[i])`` per slot), in the same process, one after
the other. Reports microseconds per call of each and their ratio (median of ``repeats``).

Run: ``python -m benchmarks.speed_policies [--slots 64] [--steps 2000] [--repeats 3]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

from controllers.observation import ANGULAR_OBS_SIZE, ANGULAR_OBS_SLICES, OBS_SIZE, OBS_SLICES
from controllers.policies import make_policy

NAMES = ("admittance", "aci", "aci_robust", "aci_rot")
DT = 0.01


def _observations(n_steps: int, n_slots: int, seed: int = 0) -> np.ndarray:
    """(n_steps, n_slots, obs_dim) forces, hand velocities and turns that move every index."""
    rng = np.random.default_rng(seed)
    obs = np.zeros((n_steps, n_slots, OBS_SIZE + ANGULAR_OBS_SIZE))
    t = (np.arange(n_steps) * DT)[:, None, None]
    obs[..., OBS_SLICES["f_ee_world"]] = 20 * np.sin(t) + rng.normal(0, 5, (n_steps, n_slots, 3))
    obs[..., OBS_SLICES["v_h_world"]] = 0.3 * np.cos(0.7 * t) + rng.normal(0, 0.02, (n_steps, n_slots, 3))
    obs[..., ANGULAR_OBS_SLICES["tau_ee_world"]] = rng.normal(0, 1.0, (n_steps, n_slots, 3))
    obs[..., ANGULAR_OBS_SLICES["omega_h_z"]] = 0.5 * np.sin(0.3 * t)
    obs[..., ANGULAR_OBS_SLICES["r_ee_human"]] = [0.9, -0.4, 0.1]
    obs[..., ANGULAR_OBS_SLICES["f_tare_world"]] = [3.0, -5.0, -20.0]
    return obs


def measure(n_slots: int = 64, n_steps: int = 2000, repeats: int = 3) -> dict[str, dict[str, float]]:
    """Per policy name: ``compiled_us`` and ``python_us`` per call for ``n_slots`` robots
    and ``speedup`` (python / compiled), medians over ``repeats``."""
    from cocarry_env.loop.builtin_policies import BuiltinPolicies

    obs = _observations(n_steps, n_slots)
    out: dict[str, dict[str, float]] = {}
    for name in NAMES:
        compiled_us, python_us = [], []
        for _ in range(repeats):
            policies = [make_policy(name, DT) for _ in range(n_slots)]
            compiled = BuiltinPolicies.from_policies(policies)
            u = np.zeros((n_slots, compiled.width))
            t0 = time.perf_counter()
            for k in range(n_steps):
                compiled.act(obs[k], out=u)
            compiled_us.append((time.perf_counter() - t0) / n_steps * 1e6)
            t0 = time.perf_counter()
            for k in range(n_steps):
                row = obs[k]
                for i, p in enumerate(policies):
                    p.act(row[i])
            python_us.append((time.perf_counter() - t0) / n_steps * 1e6)
        c, p = statistics.median(compiled_us), statistics.median(python_us)
        out[name] = {"compiled_us": c, "python_us": p, "speedup": p / c, "n_slots": n_slots}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--slots", type=int, default=64)
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    result = measure(args.slots, args.steps, args.repeats)
    for name, r in result.items():
        print(f"{name:11s} compiled {r['compiled_us']:8.2f} us  python {r['python_us']:9.1f} us  "
              f"x{r['speedup']:.0f}  ({r['n_slots']} slots per call)")
    print(json.dumps(result))


if __name__ == "__main__":
    main()
