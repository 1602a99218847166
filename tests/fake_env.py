"""A fake of the rl2ac_a1 env for trainer tests: the same observation dict, toy dynamics.

Observation contract (envs/a1/env.py): "state" [45] = [ω (3), gravity (3), command (3),
q - q_default (12), q̇ (12), a_{t-1} (12)], "history" [225] (5 states, newest first),
"privileged" [P] = [v (3), d (3), height scan (P - 6)], "velocity" [3], "q" [12].
Dynamics: each joint moves halfway to 0.25 * action per step; the body velocity follows the
mean joint motion; an episode terminates when a joint leaves ±1.5 rad.

Like the real env it ends episodes at `episode_length` (info["truncation"] = 1) and resets
itself on done (auto_reset=True; batch it with `training_env`); with auto_reset=False it is a
plain brax Env for brax's training wrapper. No MuJoCo.

Off flat ground it has a tile grid like the real one (`FakeGrid`): info["tile"] = (level, column)
[2], drawn at reset unless passed as `tile=`, kept across auto-resets; with curriculum=True each
episode end moves the robot one level up (capped), a stand-in for legged_gym's rule.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from brax.envs import base
from brax.envs.wrappers import training as brax_training

NUM_JOINTS = 12
OBS_SIZE = 45
HISTORY_LEN = 5
DT = 0.02
# A1 stand pose, FR, FL, RR, RL x (hip, thigh, calf).
Q_DEFAULT = jnp.array([-0.1, 0.8, -1.5, 0.1, 0.8, -1.5, -0.1, 1.0, -1.5, 0.1, 1.0, -1.5])


@dataclasses.dataclass(frozen=True)
class FakeTerrainConfig:
    """The field of envs.a1.config.TerrainConfig the trainer reads."""

    curriculum: bool = False


@dataclasses.dataclass(frozen=True)
class FakeConfig:
    episode_length: int = 1000
    auto_reset: bool = True
    terrain: FakeTerrainConfig = FakeTerrainConfig()
    # > 0: at this step of an episode the simulation of every robot whose command's v_x is > 0
    # blows up (NaN state and reward); like the real env's `nonfinite` rule that is a fall.
    diverge_at: int = 0


@dataclasses.dataclass(frozen=True)
class FakeGrid:
    """The fields of envs.a1.terrain.Grid the trainer reads."""

    types: tuple[str, ...] = ("rough", "stairs_up", "stairs_down")
    levels: int = 10

    @property
    def cols(self) -> int:
        return len(self.types)


class FakeA1Env(base.Env):
    """Single robot; batch it with `training_env` (auto_reset) or brax's training wrapper."""

    def __init__(self, terrain: str = "flat", scan_size: int = 11, **overrides):
        curriculum = overrides.pop("curriculum", False)  # the real env's flat name for terrain.curriculum
        self.config = FakeConfig(terrain=FakeTerrainConfig(curriculum=curriculum), **overrides)
        self.terrain_kind = terrain
        self.terrain = None if terrain == "flat" else FakeGrid()
        self.scan_size = scan_size
        self.q_default = Q_DEFAULT

    def _obs(self, phys: dict, history: jax.Array) -> dict[str, jax.Array]:
        q, qd, v = phys["q"], phys["qd"], phys["v"]
        omega = jnp.array([0.0, 0.0, qd[0] - qd[3]])
        gravity = jnp.array([0.0, 0.0, -1.0])
        state = jnp.concatenate(
            [omega * 0.25, gravity, phys["command"], q, qd * 0.05, phys["last_action"]]
        )
        history = jnp.concatenate([state, history[:-OBS_SIZE]])
        scan = jnp.full(self.scan_size, 0.0 if self.terrain is None else 0.1)
        privileged = jnp.concatenate([v, jnp.zeros(3), scan])
        return {"state": state, "history": history, "privileged": privileged, "velocity": v, "q": q}

    def reset(self, rng: jax.Array, tile=None) -> base.State:
        rng, k_q, k_cmd, k_tile = jax.random.split(rng, 4)
        phys = {
            "q": 0.05 * jax.random.normal(k_q, (NUM_JOINTS,)),
            "qd": jnp.zeros(NUM_JOINTS),
            "v": jnp.zeros(3),
            "command": jax.random.uniform(k_cmd, (3,), minval=-1.0, maxval=1.0),
            "last_action": jnp.zeros(NUM_JOINTS),
        }
        obs = self._obs(phys, jnp.zeros(HISTORY_LEN * OBS_SIZE))
        metrics = {"reward/tracking": jnp.zeros(()), "reward/action_rate": jnp.zeros(())}
        info = {"rng": rng, "step": jnp.zeros((), jnp.int32), "truncation": jnp.zeros(())}
        if self.terrain is not None:
            drawn = jax.random.randint(k_tile, (2,), 0, jnp.array([self.terrain.levels, self.terrain.cols]))
            info["tile"] = (drawn if tile is None else jnp.asarray(tile)).astype(jnp.int32)
        return base.State(phys, obs, jnp.zeros(()), jnp.zeros(()), metrics, info)

    def step(self, state: base.State, action: jax.Array) -> base.State:
        phys = state.pipeline_state
        action = jnp.clip(action, -10.0, 10.0)
        q = phys["q"] + 0.5 * (0.25 * action - phys["q"])
        qd = (q - phys["q"]) / DT
        v = 0.9 * phys["v"] + 0.1 * jnp.array([jnp.mean(qd[1::3]), jnp.mean(qd[0::3]), 0.0])
        tracking = jnp.exp(-jnp.sum(jnp.square(v[:2] - phys["command"][:2])) / 0.25)
        action_rate = -0.01 * jnp.sum(jnp.square(action - phys["last_action"]))
        steps = state.info["step"] + 1
        if self.config.diverge_at > 0:
            blow_up = (steps == self.config.diverge_at) & (phys["command"][0] > 0)
            q, v = jnp.where(blow_up, jnp.nan, q), jnp.where(blow_up, jnp.nan, v)
            tracking = jnp.where(blow_up, jnp.nan, tracking)
        new_phys = {**phys, "q": q, "qd": qd, "v": v, "last_action": action}

        fell = jnp.any(jnp.abs(q) > 1.5) | ~jnp.all(jnp.isfinite(q))
        # The time limit is the env's own only when it resets itself (else EpisodeWrapper's).
        truncated = (steps >= self.config.episode_length) & ~fell & self.config.auto_reset
        done = (fell | truncated).astype(jnp.float32)
        rng, k_reset = jax.random.split(state.info["rng"])
        out = state.replace(
            pipeline_state=new_phys,
            obs=self._obs(new_phys, state.obs["history"]),
            reward=tracking + action_rate,
            done=done,
            metrics={
                **state.metrics,  # keep wrappers' entries (brax's EvalWrapper adds "reward")
                "reward/tracking": tracking,
                "reward/action_rate": action_rate,
            },
            info={**state.info, "rng": rng, "step": steps,
                  "truncation": truncated.astype(jnp.float32)},
        )
        if not self.config.auto_reset:
            return out
        tile = None
        if self.terrain is not None:
            tile = state.info["tile"]
            if self.config.terrain.curriculum:
                tile = tile.at[0].set(jnp.minimum(tile[0] + 1, self.terrain.levels - 1))
        fresh = self.reset(k_reset, tile)
        fresh = fresh.replace(info={**fresh.info, "truncation": out.info["truncation"]})
        pick = lambda x, y: jnp.where(done > 0, x, y)  # noqa: E731
        return out.replace(
            pipeline_state=jax.tree.map(pick, fresh.pipeline_state, out.pipeline_state),
            obs=jax.tree.map(pick, fresh.obs, out.obs),
            info=jax.tree.map(pick, fresh.info, out.info),
        )

    @property
    def observation_size(self) -> dict[str, tuple[int, ...]]:
        obs = jax.eval_shape(self.reset, jax.random.PRNGKey(0)).obs
        return {k: v.shape for k, v in obs.items()}

    @property
    def action_size(self) -> int:
        return NUM_JOINTS

    @property
    def backend(self) -> str:
        return "fake"


class FakeVmap(brax_training.VmapWrapper):
    """brax's VmapWrapper whose reset also takes the real VmapEnv's tile= [B, 2], with a per-slot
    field as the real one's randomized model: an action scale [B], all ones (the same dynamics)."""

    def __init__(self, env, scale):
        super().__init__(env)
        self.scale = scale

    def slot_fields(self) -> dict:
        return {"scale": self.scale}

    def with_slot_fields(self, fields: dict) -> "FakeVmap":
        return FakeVmap(self.env, fields["scale"])

    def reset(self, rng: jax.Array, tile=None) -> base.State:
        if tile is None:
            return super().reset(rng)
        return jax.vmap(self.env.reset)(rng, jnp.asarray(tile, jnp.int32))

    def step(self, state: base.State, action: jax.Array) -> base.State:
        return super().step(state, action * self.scale[:, None])


def training_env(env: FakeA1Env, num_envs: int, rng: jax.Array) -> base.Env:
    """Batches the self-resetting env; the per-slot field stands for the real one's model."""
    del rng
    return FakeVmap(env, jnp.ones(num_envs))
