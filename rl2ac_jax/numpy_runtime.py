"""RL2AC on the robot's computer, in numpy alone: the policy at 50 Hz, the compensator at 1 kHz.

Copy this one file next to the robot-side program; it imports numpy and the standard library
only (no jax, flax, brax or mujoco). `python -m eval.export --checkpoint PATH --out policy.npz`
writes the file it loads. Every 20 ms:

    o_t   = observation(omega, gravity, command, q, qd, a_{t-1})          [45]   (env's o_t)
    o_t^H = history.push(o_t)                                              [225]  (newest first)
    out   = policy.act(o_t, o_t^H)        CENet encoder (z = mu_z) + actor mean, q_ref = q_r + q_default
    a     = q_default + action_scale * clip(out.action, +-action_clip)    joint targets

and every 1 ms, with a and q_ref held: tau = controller.step(a, q_ref, q, qd, tau_measured, stance).

The .npz file (float32 arrays, names below; the layer count comes from meta):
    encoder.{i}.kernel [n_i, n_{i+1}], encoder.{i}.bias [n_{i+1}]   CENet encoder, ELU between layers
    actor.{i}.kernel, actor.{i}.bias                                  actor mean, ELU between layers
    obs_mean.state [45], obs_std.state [45], obs_mean.history [225], obs_std.history [225]
    q_default [12]
    meta_json  a 0-d string array: JSON of sizes and settings (`read_meta`; keys in `_check`)

The controller's equations are those of rl2ac_jax/controller.py (paper Section V-B, Eq. 9-15),
repeated in `controller_step`; `Integral` is the integral law of rl2ac_jax/integral.py (with
error "q_ref_now" and swing_leak 20, the law integral_now) and `DOB` the disturbance observer of
rl2ac_jax/dob.py, the same call. tests/test_numpy_runtime.py checks all three against JAX.
"""

from __future__ import annotations

import dataclasses
import json
import pathlib
from typing import Mapping, Optional

import numpy as np

FORMAT = "rl2ac-numpy-policy"
VERSION = 1
META_KEY = "meta_json"
VARIANTS = ("diagonal", "full")
REEXPORT = "re-export it with `python -m eval.export --checkpoint CHECKPOINT --out {path}`"


class PolicyFileError(ValueError):
    """An exported policy file is missing an array, has a wrong shape or unreadable meta (one line)."""


# ---- the exported file ---------------------------------------------------------------------------


def read_meta(arrays: Mapping[str, np.ndarray], path: str = "policy file") -> dict:
    """The JSON settings stored under META_KEY of an exported file's arrays."""
    if META_KEY not in arrays:
        raise PolicyFileError(f"{path}: missing array '{META_KEY}' (the JSON of sizes and settings); "
                              + REEXPORT.format(path=path))
    try:
        meta = json.loads(str(np.asarray(arrays[META_KEY])[()]))
    except (ValueError, TypeError) as e:
        raise PolicyFileError(f"{path}: array '{META_KEY}' is not JSON ({e}); " + REEXPORT.format(path=path)) from e
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise PolicyFileError(f"{path}: '{META_KEY}' is not a {FORMAT} header; " + REEXPORT.format(path=path))
    if meta.get("version") != VERSION:
        raise PolicyFileError(f"{path}: format version {meta.get('version')!r}, this runtime reads {VERSION}; "
                              + REEXPORT.format(path=path))
    return meta


def expected_shapes(meta: dict) -> dict[str, tuple[int, ...]]:
    """Every array the file must hold (besides META_KEY) -> its shape, from the meta's sizes."""
    shapes = {}
    for net in ("encoder", "actor"):
        layers = [int(n) for n in meta[f"{net}_layers"]]
        for i, (n_in, n_out) in enumerate(zip(layers[:-1], layers[1:])):
            shapes[f"{net}.{i}.kernel"] = (n_in, n_out)
            shapes[f"{net}.{i}.bias"] = (n_out,)
    for stat in ("obs_mean", "obs_std"):
        shapes[f"{stat}.state"] = (int(meta["obs_size"]),)
        shapes[f"{stat}.history"] = (int(meta["history_size"]),)
    shapes["q_default"] = (int(meta["q_size"]),)
    return shapes


def _check(meta: dict, path: str) -> None:
    """The meta's sizes agree with each other (encoder output split, actor input)."""
    keys = ("encoder_layers", "actor_layers", "latent_size", "velocity_size", "q_size", "obs_size",
            "history_size", "action_size", "obs_clip", "v_hat_scale", "oracle_velocity", "activation")
    missing = [k for k in keys if k not in meta]
    if missing:
        raise PolicyFileError(f"{path}: meta has no {missing[0]!r}; " + REEXPORT.format(path=path))
    if meta["activation"] != "elu":
        raise PolicyFileError(f"{path}: activation {meta['activation']!r}, this runtime has 'elu' only")
    enc, act = meta["encoder_layers"], meta["actor_layers"]
    z, v, n_q = meta["latent_size"], meta["velocity_size"], meta["q_size"]
    rules = [
        (enc[0] == meta["history_size"], f"encoder input {enc[0]} != history_size {meta['history_size']}"),
        (enc[-1] == 2 * z + v + n_q, f"encoder output {enc[-1]} != 2 * {z} + {v} + {n_q} (mu_z, log var, v_hat, q_r)"),
        (act[0] == meta["obs_size"] + v + z, f"actor input {act[0]} != {meta['obs_size']} + {v} + {z} (o_t, v_hat, z)"),
        (act[-1] == meta["action_size"], f"actor output {act[-1]} != action_size {meta['action_size']}"),
    ]
    for ok, why in rules:
        if not ok:
            raise PolicyFileError(f"{path}: inconsistent meta: {why}; " + REEXPORT.format(path=path))


def validate(arrays: Mapping[str, np.ndarray], path: str = "policy file") -> dict:
    """Checks every array's presence and shape; returns the meta. Raises PolicyFileError (one line)."""
    meta = read_meta(arrays, path)
    _check(meta, path)
    for name, shape in expected_shapes(meta).items():
        if name not in arrays:
            raise PolicyFileError(f"{path}: missing array '{name}' (expected shape {shape}); "
                                  + REEXPORT.format(path=path))
        got = tuple(np.shape(arrays[name]))
        if got != shape:
            raise PolicyFileError(f"{path}: array '{name}' has shape {got}, expected {shape}; "
                                  + REEXPORT.format(path=path))
    return meta


def load(path) -> "Policy":
    """The policy of an exported .npz file. Raises PolicyFileError (one line) for a bad file."""
    path = str(path)
    if not pathlib.Path(path).is_file():
        raise PolicyFileError(f"{path}: no such file; export one with "
                              f"`python -m eval.export --checkpoint CHECKPOINT --out {path}`")
    try:
        with np.load(path, allow_pickle=False) as f:
            arrays = {k: f[k] for k in f.files}
    except (OSError, ValueError) as e:
        raise PolicyFileError(f"{path}: not a readable .npz ({type(e).__name__}: {str(e).splitlines()[0]}); "
                              + REEXPORT.format(path=path)) from e
    return Policy.from_arrays(arrays, path)


# ---- the policy (Fig. 5, grey part) ---------------------------------------------------------------


def elu(x: np.ndarray) -> np.ndarray:
    """ELU(x) = x for x > 0, exp(x) - 1 otherwise (flax.linen.elu, alpha 1)."""
    return np.where(x > 0, x, np.expm1(np.minimum(x, 0)))


def mlp(layers: list[tuple[np.ndarray, np.ndarray]], x: np.ndarray) -> np.ndarray:
    """Dense layers x @ W + b with ELU between them, a linear last layer (rl2ac_jax.cenet.MLP)."""
    for kernel, bias in layers[:-1]:
        x = elu(x @ kernel + bias)
    kernel, bias = layers[-1]
    return x @ kernel + bias


@dataclasses.dataclass(frozen=True)
class PolicyOutput:
    """One 50 Hz step; leading axes [...] are those of the observation."""

    action: np.ndarray  # [..., 12] a_t, the actor's mean (raw: scale and clip with joint_targets)
    q_ref: np.ndarray  # [..., 12] q_r + q_default, absolute joint angles (rad), the controller's reference
    q_r: np.ndarray  # [..., 12] CENet's estimate of q_{t+1} - q_default
    v_hat: np.ndarray  # [..., 3] body linear velocity estimate (m/s)
    z: np.ndarray  # [..., 16] latent mean mu_z


@dataclasses.dataclass(frozen=True)
class Policy:
    """CENet encoder + actor mean with the trainer's normaliser, as rl2ac_jax.policy.act runs them."""

    encoder: list
    actor: list
    obs_mean: dict
    obs_std: dict
    q_default: np.ndarray
    meta: dict

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray], path: str = "policy file") -> "Policy":
        meta = validate(arrays, path)
        f32 = lambda name: np.asarray(arrays[name], np.float32)  # noqa: E731

        def layers(net):
            n = len(meta[f"{net}_layers"]) - 1
            return [(f32(f"{net}.{i}.kernel"), f32(f"{net}.{i}.bias")) for i in range(n)]

        return cls(
            encoder=layers("encoder"),
            actor=layers("actor"),
            obs_mean={k: f32(f"obs_mean.{k}") for k in ("state", "history")},
            obs_std={k: f32(f"obs_std.{k}") for k in ("state", "history")},
            q_default=f32("q_default"),
            meta=meta,
        )

    def normalize(self, key: str, x: np.ndarray) -> np.ndarray:
        """(x - mean) / std, clipped to +-obs_clip (brax running_statistics.normalize)."""
        x = (np.asarray(x, np.float32) - self.obs_mean[key]) / self.obs_std[key]
        clip = self.meta["obs_clip"]
        return x if clip is None else np.clip(x, -clip, clip)

    def act(self, state: np.ndarray, history: np.ndarray, velocity: Optional[np.ndarray] = None) -> PolicyOutput:
        """o_t [..., 45], o_t^H [..., 225] -> PolicyOutput (deterministic: z = mu_z, the actor's mean).

        velocity: the true body velocity [..., 3] (m/s), read only by an "oracle velocity" policy
        (meta oracle_velocity; it replaces v_hat at the actor's input, not in the output).
        """
        m = self.meta
        out = mlp(self.encoder, self.normalize("history", history))
        z_size, v_size = m["latent_size"], m["velocity_size"]
        z_mean = out[..., :z_size]  # then log sigma_z^2 [z_size:2 z_size], unused (z = mu_z)
        v_hat = out[..., 2 * z_size:2 * z_size + v_size]
        q_r = out[..., 2 * z_size + v_size:]
        if m["oracle_velocity"]:
            if velocity is None:
                raise ValueError("this policy was trained with oracle_velocity: pass velocity= (m/s, body frame)")
            v_in = np.asarray(velocity, np.float32)
        else:
            v_in = v_hat
        x = np.concatenate([self.normalize("state", state), v_in * np.float32(m["v_hat_scale"]), z_mean], axis=-1)
        action = mlp(self.actor, x)
        return PolicyOutput(action=action, q_ref=q_r + self.q_default, q_r=q_r, v_hat=v_hat, z=z_mean)

    def joint_targets(self, action: np.ndarray) -> np.ndarray:
        """a = q_default + action_scale * clip(action, +-action_clip) [..., 12], as the env applies it."""
        env = self.meta["env"]
        clip = env["action_clip"]
        return self.q_default + env["action_scale"] * np.clip(action, -clip, clip)


# ---- observations (envs/a1/env.py `_policy_obs`, Section V-A) ------------------------------------


def quat_rotate_inv(quat: np.ndarray, v: np.ndarray) -> np.ndarray:
    """R(quat)^T v: a world vector in the body frame; quat (w, x, y, z) [4], v [3]."""
    w, xyz = quat[0], np.asarray(quat[1:])
    t = 2.0 * np.cross(xyz, v)
    return v - w * t + np.cross(xyz, t)


def projected_gravity(quat: np.ndarray) -> np.ndarray:
    """R(quat)^T [0, 0, -1]: gravity's direction in the body frame [3]; [0, 0, -1] upright."""
    return quat_rotate_inv(np.asarray(quat, np.float64), np.array([0.0, 0.0, -1.0]))


def observation(meta: dict, q_default: np.ndarray, omega, gravity, command, q, qd, last_action) -> np.ndarray:
    """o_t [45] = [omega * 0.25, gravity, command * (2, 2, 0.25), q - q_default, qd * 0.05, a_{t-1}].

    omega: body-frame angular velocity [3] (rad/s); gravity: projected gravity [3]; command:
    (vx, vy, yaw rate) [3]; q, qd: joint angles and speeds [12]; last_action: the previous raw
    policy action after clipping [12]. Scales from meta["env"] (the env's when exported).
    """
    env = meta["env"]
    return np.concatenate([
        np.asarray(omega) * env["obs_scale_ang_vel"],
        np.asarray(gravity),
        np.asarray(command) * np.asarray(env["command_scale"]),
        np.asarray(q) - q_default,
        np.asarray(qd) * env["obs_scale_dof_vel"],
        np.asarray(last_action),
    ]).astype(np.float32)


class History:
    """o_t^H: the last H observations, newest first, flattened [H * 45] (the env's "history")."""

    def __init__(self, first: np.ndarray, length: int = 5):
        self.frames = np.tile(np.asarray(first, np.float32), (length, 1))  # reset: H copies of o_0

    def push(self, obs: np.ndarray) -> np.ndarray:
        self.frames = np.concatenate([np.asarray(obs, np.float32)[None], self.frames[:-1]], axis=0)
        return self.flat

    @property
    def flat(self) -> np.ndarray:
        return self.frames.reshape(-1)

    @property
    def newest(self) -> np.ndarray:
        return self.frames[0]


# ---- the RL2AC compensator (Section V-B, Algorithm 1) --------------------------------------------


@dataclasses.dataclass(frozen=True)
class ControllerParams:
    """rl2ac_jax.controller.Params in numpy: kp, kd scalar or [n]; gamma0 scalar, [n] or [n, n].

    kappa weighs the prediction error (Eq. 12); lambda0, k0 bound the forgetting rate and the gain
    (Eq. 14); dt is the substep (s); k_hat_max the projection bound on |K_hat| (None: off);
    tau_limit clips the command (None: unclipped); sigma the leakage of K_hat in 1/s (0: Eq. 12
    as the paper writes it; see controller.Params).
    """

    kp: object = 30.0
    kd: object = 0.75
    kappa: float = 1.2
    lambda0: float = 1.0
    k0: float = 20.0
    gamma0: object = 1.0
    dt: float = 0.001
    k_hat_max: Optional[float] = 1000.0
    tau_limit: Optional[float] = None
    sigma: float = 0.0
    variant: str = "diagonal"

    def __post_init__(self):
        if self.variant not in VARIANTS:
            raise ValueError(f"ControllerParams.variant={self.variant!r}: must be one of {VARIANTS}")
        g0 = np.asarray(self.gamma0, np.float64)
        rules = [
            ("kp", np.all(np.asarray(self.kp) > 0), "must be > 0"),
            ("kd", np.all(np.asarray(self.kd) > 0), "must be > 0"),
            ("kappa", self.kappa >= 0, "must be >= 0"),
            ("lambda0", self.lambda0 >= 0, "must be >= 0"),
            ("k0", self.k0 > 0, "must be > 0"),
            ("dt", self.dt > 0, "must be > 0"),
            ("lambda0", self.dt * self.lambda0 <= 1.0, "dt * lambda0 must be <= 1"),
            ("sigma", self.sigma >= 0 and self.dt * self.sigma <= 1.0, "must be >= 0 with dt * sigma <= 1"),
            ("gamma0", np.all(g0 > 0) if g0.ndim < 2 else bool(np.all(np.linalg.eigvalsh(g0) > 0)),
             "must be positive (definite)"),
            ("gamma0", (np.linalg.norm(g0) if g0.ndim == 2 else np.max(np.abs(g0))) < self.k0,
             f"norm(gamma0) must be < k0={self.k0}"),
            ("k_hat_max", self.k_hat_max is None or self.k_hat_max > 0, "must be > 0 or None"),
            ("tau_limit", self.tau_limit is None or np.all(np.asarray(self.tau_limit) > 0), "must be > 0 or None"),
        ]
        for name, ok, rule in rules:
            if not ok:
                raise ValueError(f"ControllerParams.{name}={getattr(self, name)!r}: {rule}")


@dataclasses.dataclass
class ControllerState:
    """k_hat: K_hat [n] or [n, n]; gamma: Gamma [n] or [n, n] (SPD); tau_prev: last command [n]
    (for eps, Eq. 11); tau_comp: last compensation stance * K_hat^T phi [n]."""

    k_hat: np.ndarray
    gamma: np.ndarray
    tau_prev: np.ndarray
    tau_comp: np.ndarray


def controller_init(params: ControllerParams, num_joints: int = 12) -> ControllerState:
    """K_hat = 0, Gamma = Gamma0, no previous torque."""
    n = num_joints
    g0 = np.asarray(params.gamma0, np.float64)
    if params.variant == "diagonal":
        gamma = np.broadcast_to(np.diagonal(g0) if g0.ndim == 2 else g0, (n,)).copy()
        k_hat = np.zeros(n)
    else:
        gamma = g0.copy() if g0.ndim == 2 else np.diag(np.broadcast_to(g0, (n,)))
        if np.linalg.norm(gamma) >= params.k0:
            raise ValueError(f"ControllerParams.gamma0={params.gamma0!r}: the full variant's Gamma0 has Frobenius "
                             f"norm {np.linalg.norm(gamma):.3g} >= k0={params.k0}; use a smaller gamma0")
        k_hat = np.zeros((n, n))
    return ControllerState(k_hat=k_hat, gamma=gamma, tau_prev=np.zeros(n), tau_comp=np.zeros(n))


def pd_torque(kp, kd, action, q, qd) -> np.ndarray:
    """Eq. (2): tau = Kp (a - q) - Kd qd."""
    return kp * (action - q) - kd * qd


def _gamma_norm(params: ControllerParams, gamma: np.ndarray):
    """|Gamma| of Eq. (14): per joint |Gamma_j| (diagonal), the Frobenius norm (full)."""
    return np.abs(gamma) if params.variant == "diagonal" else np.linalg.norm(gamma)


def forgetting_rate(params: ControllerParams, gamma: np.ndarray):
    """Eq. (14): lambda = lambda0 (1 - |Gamma| / k0), clipped to [0, lambda0]."""
    return np.clip(params.lambda0 * (1.0 - _gamma_norm(params, gamma) / params.k0), 0.0, params.lambda0)


def update_gamma(params: ControllerParams, gamma: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """Eq. (13)-(14), one dt in information form: P <- (1 - dt lambda) P + dt phi phi^T, P = Gamma^-1.

    c = 1 - dt lambda is written (1 - dt lambda0) + dt lambda0 min(|Gamma| / k0, 1) (the same
    number, without cancellation when dt lambda0 is near 1). Diagonal: Gamma / (c + dt phi^2 Gamma).
    Full: Sherman-Morrison, (Gamma - u u^T / (c / dt + phi^T u)) / c with u = Gamma phi, symmetrised.
    """
    dt = params.dt
    c = (1.0 - dt * params.lambda0) + dt * params.lambda0 * np.minimum(_gamma_norm(params, gamma) / params.k0, 1.0)
    if params.variant == "diagonal":
        return gamma / (c + dt * phi * phi * gamma)
    u = gamma @ phi
    new = (gamma - np.outer(u, u) / (c / dt + phi @ u)) / c
    return 0.5 * (new + new.T)


def controller_step(params: ControllerParams, state: ControllerState, action, q_ref, q, qd, tau_measured,
                    stance) -> tuple[ControllerState, np.ndarray]:
    """One 1 kHz substep of RL2AC (Algorithm 1, lines 4-6); all arguments [n].

        phi    = a - q_ref                                   (Eq. 9, regressor)
        Gamma <- update_gamma(Gamma, phi)                     (Eq. 13-14)
        s      = qd - alpha (q_ref - q),  alpha = Kp / Kd     (Eq. 10, K_s = K_d)
        eps    = tau_measured - tau_prev                      (Eq. 11, prediction error)
        K_hat <- K_hat - dt Gamma phi (s + kappa eps)^T       (Eq. 12, stance joints only)
        tau    = stance * K_hat^T phi + Kp (a - q) - Kd qd    (Eq. 15)

    action: joint targets a (rad, absolute); q_ref: q_r + q_default (rad, absolute); q, qd:
    measured joints; tau_measured: the torque delivered in the previous substep (tau_r of Eq. 11);
    stance: 1 where the joint's leg touches the ground, else 0. Diagonal: K_hat, Gamma per joint;
    full: [n, n], output joint j adapts only in stance. Returns (new state, tau clipped to tau_limit).
    """
    action, q_ref, q, qd = (np.asarray(x, np.float64) for x in (action, q_ref, q, qd))
    tau_measured, stance = np.asarray(tau_measured, np.float64), np.asarray(stance, np.float64)
    phi = action - q_ref  # Eq. (9)
    gamma = update_gamma(params, state.gamma, phi)  # Eq. (13)-(14)
    alpha = np.asarray(params.kp) / np.asarray(params.kd)
    s = qd - alpha * (q_ref - q)  # Eq. (10)
    eps = tau_measured - state.tau_prev  # Eq. (11)
    err = s + params.kappa * eps
    # sigma-modification (Params.sigma; 0: Eq. 12 as written). It leaks every joint's K_hat, in
    # swing too: only the adaptation term is stance-gated.
    leak = 1.0 - params.dt * params.sigma
    if params.variant == "diagonal":
        k_hat = leak * state.k_hat - params.dt * stance * gamma * phi * err  # Eq. (12), per joint
        if params.k_hat_max is not None:
            k_hat = np.clip(k_hat, -params.k_hat_max, params.k_hat_max)
        tau_comp = stance * k_hat * phi
    else:
        k_hat = leak * state.k_hat - params.dt * np.outer(gamma @ phi, stance * err)  # Eq. (12), [n_in, n_out]
        if params.k_hat_max is not None:
            k_hat = np.clip(k_hat, -params.k_hat_max, params.k_hat_max)
        tau_comp = stance * (k_hat.T @ phi)
    tau = tau_comp + pd_torque(params.kp, params.kd, action, q, qd)  # Eq. (15)
    if params.tau_limit is not None:
        tau = np.clip(tau, -params.tau_limit, params.tau_limit)
    return ControllerState(k_hat=k_hat, gamma=gamma, tau_prev=tau, tau_comp=tau_comp), tau


class _Loop:
    """A 1 kHz law as a robot loop holds it: `tau = law.step(a, q_ref, q, qd, tau_measured, stance)`;
    subclasses name the law's init and step functions (`_init`, `_step`)."""

    def __init__(self, params, num_joints: int = 12):
        self.params, self.num_joints = params, num_joints
        self.reset()

    def reset(self) -> None:
        self.state = self._init(self.params, self.num_joints)

    def step(self, action, q_ref, q, qd, tau_measured, stance) -> np.ndarray:
        self.state, tau = self._step(self.params, self.state, action, q_ref, q, qd, tau_measured, stance)
        return tau


class RL2AC(_Loop):
    """The compensator as a robot loop holds it: `tau = rl2ac.step(a, q_ref, q, qd, tau_measured, stance)`."""

    _init, _step = staticmethod(controller_init), staticmethod(controller_step)


# ---- integral action referenced to now (rl2ac_jax/integral.py, rl2ac_jax/reference.py) ---------

INTEGRAL_ERRORS = ("q_ref", "action", "q_ref_now")


@dataclasses.dataclass(frozen=True)
class IntegralParams:
    """rl2ac_jax.integral.Params in numpy. error "q_ref_now" with swing_leak 20 (law integral_now)
    is the one that leaves an undisturbed gait alone and wins under a leg torque (RESULTS.md,
    compensators); the defaults here are the Params' (swing_leak 0: held in swing)."""

    kp: object = 30.0
    kd: object = 0.75
    ki: float = 100.0
    tau_i_max: float = 10.0
    dt: float = 0.001
    policy_dt: float = 0.02
    tau_limit: Optional[float] = None
    error: str = "q_ref"
    swing_leak: float = 0.0  # 1/s: the integral's decay rate in swing (0: held)

    def __post_init__(self):
        if self.error not in INTEGRAL_ERRORS:
            raise ValueError(f"IntegralParams.error={self.error!r}: must be one of {INTEGRAL_ERRORS}")
        for name in ("kp", "kd", "ki", "tau_i_max", "dt", "policy_dt"):
            if not np.all(np.asarray(getattr(self, name)) > 0):
                raise ValueError(f"IntegralParams.{name}={getattr(self, name)!r}: must be > 0")
        if self.tau_limit is not None and not np.all(np.asarray(self.tau_limit) > 0):
            raise ValueError(f"IntegralParams.tau_limit={self.tau_limit!r}: must be > 0 or None")
        if not np.all(np.asarray(self.swing_leak) >= 0):
            raise ValueError(f"IntegralParams.swing_leak={self.swing_leak!r}: must be >= 0 (1/s; 0: held)")


@dataclasses.dataclass(kw_only=True)
class NowState:
    """What the integral and the DOB both carry: tau_prev, tau_comp, the last command and its
    compensation term [n]; q_ref_last, q_ref_start, t, primed, the reference for now (its last
    q_ref, the prediction for this policy step's start, seconds into the step, whether a q_ref was
    seen; `reference_now`)."""

    tau_prev: np.ndarray
    tau_comp: np.ndarray
    q_ref_last: np.ndarray
    q_ref_start: np.ndarray
    t: float = 0.0
    primed: bool = False


def _now_start(num_joints: int) -> dict:
    """NowState's fields before the first substep (all zero, not primed)."""
    z = np.zeros(num_joints)
    return dict(tau_prev=z.copy(), tau_comp=z.copy(), q_ref_last=z.copy(), q_ref_start=z.copy())


def _now_after(tau, tau_comp, q_ref, start, t) -> dict:
    """NowState's fields after a substep that sent tau (its compensation tau_comp) for q_ref."""
    return dict(tau_prev=tau, tau_comp=tau_comp, q_ref_last=q_ref.copy(), q_ref_start=start, t=t, primed=True)


@dataclasses.dataclass(kw_only=True)
class IntegralState(NowState):
    """xi: the stance-gated integral of the error [n]; tau_comp is its term; the rest NowState's."""

    xi: np.ndarray


def integral_init(params: IntegralParams, num_joints: int = 12) -> IntegralState:
    return IntegralState(xi=np.zeros(num_joints), **_now_start(num_joints))


def reference_now(state: NowState, q_ref, q, dt, policy_dt) -> tuple[np.ndarray, np.ndarray, float]:
    """(r, start, t): the line from the last policy step's prediction to this one's, at t s into
    the step (a new step is a changed q_ref; before the first, the start is the measured q)."""
    if not state.primed or np.any(q_ref != state.q_ref_last):
        start, t = (state.q_ref_last if state.primed else q), 0.0
    else:
        start, t = state.q_ref_start, state.t + dt
    return start + np.clip(t / policy_dt, 0.0, 1.0) * (q_ref - start), start, t


def integral_step(params: IntegralParams, state: IntegralState, action, q_ref, q, qd, tau_measured,
                  stance) -> tuple[IntegralState, np.ndarray]:
    """One 1 kHz substep (all [n]; tau_measured unused):

        e    = r - q (error "q_ref_now", r the reference for now), q_ref - q, or a - q
        rho  = 1 - (1 - exp(-dt swing_leak)) (1 - stance)       (1 in stance and when swing_leak = 0)
        xi  <- clip(rho xi + dt stance e, -tau_i_max / Ki, tau_i_max / Ki)
        tau  = Kp (a - q) - Kd qd + stance Ki xi
    """
    del tau_measured
    action, q_ref, q, qd, stance = (np.asarray(x, np.float64) for x in (action, q_ref, q, qd, stance))
    r, start, t = reference_now(state, q_ref, q, params.dt, params.policy_dt)
    target = {"q_ref_now": r, "q_ref": q_ref, "action": action}[params.error]
    bound = params.tau_i_max / params.ki
    rho = 1.0 - (1.0 - np.exp(-params.dt * params.swing_leak)) * (1.0 - stance)
    xi = np.clip(rho * state.xi + params.dt * stance * (target - q), -bound, bound)
    tau_comp = stance * params.ki * xi
    tau = tau_comp + pd_torque(params.kp, params.kd, action, q, qd)
    if params.tau_limit is not None:
        tau = np.clip(tau, -params.tau_limit, params.tau_limit)
    return IntegralState(xi=xi, **_now_after(tau, tau_comp, q_ref, start, t)), tau


class Integral(_Loop):
    """Integral action as a robot loop holds it: `tau = law.step(a, q_ref, q, qd, tau_measured, stance)`,
    the same call as RL2AC's."""

    _init, _step = staticmethod(integral_init), staticmethod(integral_step)


# ---- the disturbance observer (rl2ac_jax/dob.py) -----------------------------------------------

DOB_REFERENCES = ("q_ref", "now")


@dataclasses.dataclass(frozen=True)
class DOBParams:
    """rl2ac_jax.dob.Params in numpy. inertia: J_n [n] (or scalar), kg m^2; the exported file
    holds the A1's (`dob_params(meta, ...)`). The defaults are the env's (w_c 5 rad/s, |d_hat| <= 15
    Nm; envs/a1/constants.py); under the hip-mirrored leg torque inertia_scale 0 tracks a little
    better still (RESULTS.md, "What slows the DOB")."""

    inertia: object
    kp: object = 30.0
    kd: object = 0.75
    inertia_scale: float = 1.0
    cutoff: float = 5.0
    d_max: float = 15.0
    dt: float = 0.001
    policy_dt: float = 0.02
    tau_limit: Optional[float] = None
    nominal_load: bool = True
    reference: str = "q_ref"

    def __post_init__(self):
        if self.reference not in DOB_REFERENCES:
            raise ValueError(f"DOBParams.reference={self.reference!r}: must be one of {DOB_REFERENCES}")
        for name in ("inertia", "kp", "kd", "cutoff", "d_max", "dt", "policy_dt"):
            if not np.all(np.asarray(getattr(self, name)) > 0):
                raise ValueError(f"DOBParams.{name}={getattr(self, name)!r}: must be > 0")
        if not np.all(np.asarray(self.inertia_scale) >= 0):
            raise ValueError(f"DOBParams.inertia_scale={self.inertia_scale!r}: must be >= 0 (0: no J_n qd term)")
        if self.tau_limit is not None and not np.all(np.asarray(self.tau_limit) > 0):
            raise ValueError(f"DOBParams.tau_limit={self.tau_limit!r}: must be > 0 or None")
        if not np.all(np.asarray(self.cutoff) * self.dt <= 1.0):
            raise ValueError(f"DOBParams.cutoff={self.cutoff!r}: cutoff * dt must be <= 1 (forward Euler)")


@dataclasses.dataclass(kw_only=True)
class DOBState(NowState):
    """p: the observer's filter state [n]; d_hat: the estimate [n]; tau_comp is its compensation
    -stance d_hat; the rest NowState's."""

    p: np.ndarray
    d_hat: np.ndarray


def dob_init(params: DOBParams, num_joints: int = 12) -> DOBState:
    return DOBState(p=np.zeros(num_joints), d_hat=np.zeros(num_joints), **_now_start(num_joints))


def dob_step(params: DOBParams, state: DOBState, action, q_ref, q, qd, tau_measured,
             stance) -> tuple[DOBState, np.ndarray]:
    """One 1 kHz substep (all [n]; tau_measured: the torque the joint received the substep before):

        E      = Kp (a - q_ref)   or, reference "now", Kp (a - r) - Kd r_dot      (what the policy expects)
        tau_o  = tau_measured - E          (tau_measured alone when nominal_load is False)
        p     <- p + dt w_c (w_c J qd + tau_o - p),   J = inertia_scale J_n
        d_hat  = clip(w_c J qd - p, -d_max, d_max)
        tau    = Kp (a - q) - Kd qd - stance d_hat
    """
    action, q_ref, q, qd, tau_measured, stance = (np.asarray(x, np.float64)
                                                  for x in (action, q_ref, q, qd, tau_measured, stance))
    r, start, t = reference_now(state, q_ref, q, params.dt, params.policy_dt)
    if params.reference == "now":
        expected = pd_torque(params.kp, params.kd, action, r, (q_ref - start) / params.policy_dt)
    else:
        expected = params.kp * (action - q_ref)
    tau_o = tau_measured - expected if params.nominal_load else tau_measured
    w, jn = params.cutoff, params.inertia_scale * np.asarray(params.inertia, np.float64)
    p = state.p + params.dt * w * (w * jn * qd + tau_o - state.p)
    d_hat = np.clip(w * jn * qd - p, -params.d_max, params.d_max)
    tau_comp = -stance * d_hat
    tau = tau_comp + pd_torque(params.kp, params.kd, action, q, qd)
    if params.tau_limit is not None:
        tau = np.clip(tau, -params.tau_limit, params.tau_limit)
    return DOBState(p=p, d_hat=d_hat, **_now_after(tau, tau_comp, q_ref, start, t)), tau


class DOB(_Loop):
    """The disturbance observer as a robot loop holds it: `tau = law.step(a, q_ref, q, qd, tau_measured,
    stance)`, the same call as RL2AC's."""

    _init, _step = staticmethod(dob_init), staticmethod(dob_step)


def dob_params(meta: dict, **settings) -> DOBParams:
    """DOBParams with the exported env's Kp, Kd, dt, torque limit and J_n; settings override them
    (cutoff, inertia_scale, d_max, reference, ...)."""
    env = meta["env"]
    if "nominal_inertia" not in env and "inertia" not in settings:
        raise PolicyFileError("policy file: meta has no 'nominal_inertia' (exported before the DOB was in "
                              "this runtime); re-export it with `python -m eval.export`, or pass inertia=")
    base = dict(kp=env["kp"], kd=env["kd"], dt=env["sim_dt"], tau_limit=env["torque_limit"],
                inertia=np.asarray(env.get("nominal_inertia", 0.0), np.float64))
    base.update(settings)
    return DOBParams(**base)


def controller_params(meta: dict, **settings) -> ControllerParams:
    """ControllerParams with the exported env's Kp, Kd, dt and torque limit; settings override them
    (kappa, lambda0, k0, variant, ...; the paper's per experiment are in controller.PAPER_SETTINGS)."""
    env = meta["env"]
    base = dict(kp=env["kp"], kd=env["kd"], dt=env["sim_dt"], tau_limit=env["torque_limit"])
    base.update(settings)
    return ControllerParams(**base)


__all__ = [
    "FORMAT", "VERSION", "META_KEY", "PolicyFileError", "load", "validate", "read_meta", "expected_shapes",
    "Policy", "PolicyOutput", "elu", "mlp", "observation", "History", "quat_rotate_inv", "projected_gravity",
    "ControllerParams", "ControllerState", "controller_init", "controller_step", "forgetting_rate",
    "update_gamma", "pd_torque", "RL2AC", "controller_params", "NowState", "IntegralParams", "IntegralState",
    "integral_init", "integral_step", "reference_now", "Integral", "DOBParams", "DOBState", "dob_init", "dob_step", "DOB",
    "dob_params",
]
