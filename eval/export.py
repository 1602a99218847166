"""`python -m eval.export`: a checkpoint -> one plain .npz that rl2ac_jax/numpy_runtime.py runs.

    python -m eval.export --checkpoint checkpoints/rl2ac_a1 --out policy.npz
    python -m eval.export --checkpoint untrained --out /tmp/untrained.npz      (random weights, tests)

The file holds the CENet encoder and actor-mean weights, the normaliser's mean / std of "state"
and "history", q_default, and (array "meta_json", a 0-d string) a JSON of the sizes and
settings: layer sizes, activation, obs_clip, V_HAT_SCALE, latent size, oracle_velocity, and the
env's action scale, PD gains, torque limit, substep and observation scales. The layout is
documented in rl2ac_jax/numpy_runtime.py. The decoder (training only), the action std and the
critic are left out. Written atomically (a temporary file, then os.replace).
"""

from __future__ import annotations

import dataclasses
import datetime
import io
import json
import os
import pathlib
import sys
from typing import Any

import numpy as np
import tyro

from envs.a1 import constants
from envs.a1 import env as env_lib
from envs.a1 import model as a1_model
from rl2ac_jax import numpy_runtime as rt
from rl2ac_jax import policy as policy_lib


def _dense_layers(tree: Any) -> list[tuple[np.ndarray, np.ndarray]]:
    """[(kernel, bias)] of flax Dense_0, Dense_1, ... in order."""
    names = sorted((k for k in tree if k.startswith("Dense_")), key=lambda k: int(k.split("_")[1]))
    return [(np.asarray(tree[k]["kernel"], np.float32), np.asarray(tree[k]["bias"], np.float32)) for k in names]


def env_settings() -> dict:
    """What the robot side needs from the env (envs/a1/env.py, constants.py) beside the networks."""
    cfg = env_lib.EnvConfig()
    return {
        "action_scale": constants.ACTION_SCALE,
        "action_clip": cfg.action_clip,
        "kp": cfg.kp,
        "kd": cfg.kd,
        "torque_limit": constants.TORQUE_LIMIT,
        "sim_dt": constants.SIM_DT,
        "n_substeps": cfg.sim.n_substeps,
        "history": env_lib.HISTORY,
        "obs_scale_ang_vel": env_lib.OBS_SCALE_ANG_VEL,
        "obs_scale_dof_vel": env_lib.OBS_SCALE_DOF_VEL,
        "command_scale": list(env_lib.COMMAND_SCALE),
        "joint_names": list(constants.JOINT_NAMES),
        "nominal_inertia": [float(j) for j in a1_model.nominal_inertia(a1_model.load_mj_model())],  # J_n, the DOB's
    }


def policy_arrays(policy: policy_lib.Policy, source: str = "") -> dict[str, np.ndarray]:
    """Every array of the exported file (numpy_runtime's layout), META_KEY included."""
    cfg = policy.cenet.config
    encoder = _dense_layers(policy.cenet_params["params"]["encoder"])
    actor = _dense_layers(policy.actor_params["params"]["MLP_0"])
    arrays: dict[str, np.ndarray] = {}
    for net, layers in (("encoder", encoder), ("actor", actor)):
        for i, (kernel, bias) in enumerate(layers):
            arrays[f"{net}.{i}.kernel"], arrays[f"{net}.{i}.bias"] = kernel, bias
    for k in policy_lib.POLICY_OBS_KEYS:
        arrays[f"obs_mean.{k}"] = np.asarray(policy.obs_mean[k], np.float32)
        arrays[f"obs_std.{k}"] = np.asarray(policy.obs_std[k], np.float32)
    arrays["q_default"] = np.asarray(policy.q_default, np.float32)
    meta = {
        "format": rt.FORMAT,
        "version": rt.VERSION,
        "activation": "elu",
        "encoder_layers": [int(encoder[0][0].shape[0])] + [int(b.shape[0]) for _, b in encoder],
        "actor_layers": [int(actor[0][0].shape[0])] + [int(b.shape[0]) for _, b in actor],
        "encoder_hidden": list(cfg.encoder_hidden),
        "actor_hidden": list(policy.actor.hidden),
        "encoder_split": ["z_mean", "z_log_var", "v_hat", "q_r"],
        "latent_size": cfg.latent_size,
        "velocity_size": cfg.velocity_size,
        "q_size": cfg.q_size,
        "obs_size": int(arrays["obs_mean.state"].shape[0]),
        "history_size": int(arrays["obs_mean.history"].shape[0]),
        "action_size": int(policy.actor.action_size),
        "obs_clip": None if policy.obs_clip is None else float(policy.obs_clip),
        "v_hat_scale": policy_lib.V_HAT_SCALE,
        "oracle_velocity": bool(policy.oracle_velocity),
        "env": env_settings(),
        "source": source,
        "exported": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }
    arrays[rt.META_KEY] = np.array(json.dumps(meta))
    rt.validate(arrays, source or "export")  # the file we write is one the runtime reads
    return arrays


def write_npz(path, arrays: dict[str, np.ndarray]) -> pathlib.Path:
    """np.savez to `path` atomically: a temporary file beside it, then os.replace."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(buf.getvalue())
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    return path


def export(checkpoint: str | None, out) -> pathlib.Path:
    """Loads `checkpoint` (a path, "untrained", or None for the shipped one) and writes `out`."""
    from eval import policies

    policy, label = policies.resolve(checkpoint)
    return write_npz(out, policy_arrays(policy, label))


@dataclasses.dataclass(frozen=True)
class Args:
    checkpoint: str | None = None
    """Checkpoint folder written by `python -m train`; 'untrained' for random weights; default the shipped one."""
    out: str = "policy.npz"
    """The .npz to write."""


def main(argv=None) -> int:
    args = tyro.cli(Args, args=argv)
    from rl2ac_jax.checkpoint_io import CheckpointError

    try:
        path = export(args.checkpoint, args.out)
    except (CheckpointError, FileNotFoundError, ValueError) as e:
        print(f"error: {str(e).splitlines()[0] if str(e) else type(e).__name__} "
              "(pass --checkpoint PATH, or --checkpoint untrained)", file=sys.stderr)
        return 2
    meta = rt.load(path).meta
    print(f"wrote {path}: encoder {meta['encoder_layers']}, actor {meta['actor_layers']}, "
          f"obs_clip {meta['obs_clip']}, oracle_velocity {meta['oracle_velocity']} (from {meta['source']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
