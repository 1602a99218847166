"""PPO learns in the right direction: tests that fail when the update's signs or clip are wrong.

- make_batch's GAE against a loop written out by hand (brax's compute_gae convention).
- One Adam step raises log π(a) of a sample with advantage > 0 and lowers it when < 0.
- The ratio clip: a sample past 1 ± ε on the side the clip cuts gives no policy gradient.
- The real trainer (loop.make_trainer / loop.run) improves the reward of a tiny bandit env.

Flipping the advantage's sign, the policy loss's sign or dropping the clip fails one of them.
"""

import dataclasses
import functools

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs import base
from brax.training import types

from rl2ac_jax import policy as rl2ac_policy
from rl2ac_jax.cenet import CENetConfig, CENetTargets
from rl2ac_jax.networks import ActorCriticConfig
from train import loop, losses, update
from train.config import PPOConfig, TrainConfig
from train.state import init_training_state, make_networks, make_optimizer

# The bandit's observation entries (the trainer's contract: state, history, privileged,
# velocity [3], q [12]) and its action.
SIZES = {"state": 4, "history": 8, "privileged": 2, "velocity": 3, "q": 12}
ACTION = 2
TARGET = 1.0  # the best action, in every dimension

# init std 1.0 (not the default 0.5): the bandit's first reward must be far from its optimum.
SMALL_NETWORKS = ActorCriticConfig(actor_hidden=(32, 32), critic_hidden=(32, 32), init_std=1.0)
SMALL_CENET = CENetConfig(encoder_hidden=(32,), decoder_hidden=(32,))


class Bandit(base.Env):
    """One step per episode: reward -mean((a - TARGET)²), then the episode terminates.

    A Normal policy π = N(μ, σ²) earns -mean((μ - TARGET)² + σ²) on average: -2 at the
    initial μ ≈ 0, σ = 1; moving μ towards TARGET and shrinking σ raises it towards 0.
    The observations are random (a context the reward ignores).
    """

    def reset(self, rng: jax.Array) -> base.State:
        keys = jax.random.split(rng, 3)
        state = jax.random.normal(keys[0], (SIZES["state"],))
        obs = {
            "state": state,
            "history": jnp.concatenate([state, state]),
            "privileged": jax.random.normal(keys[1], (SIZES["privileged"],)),
            "velocity": jnp.zeros(SIZES["velocity"]),
            "q": jnp.zeros(SIZES["q"]),
        }
        return base.State(None, obs, jnp.zeros(()), jnp.zeros(()), {}, {"rng": keys[2]})

    def step(self, state: base.State, action: jax.Array) -> base.State:
        action = jnp.clip(action, -5.0, 5.0)
        reward = -jnp.mean(jnp.square(action - TARGET))
        return state.replace(reward=reward, done=jnp.ones(()))

    @property
    def observation_size(self):
        return {k: (n,) for k, n in SIZES.items()}

    @property
    def action_size(self) -> int:
        return ACTION

    @property
    def backend(self) -> str:
        return "bandit"


def bandit_config(iterations: int = 1, **ppo) -> TrainConfig:
    num_envs, unroll = 32, 4
    return TrainConfig(
        env_name="bandit",
        wrapper="brax",  # vmap + EpisodeWrapper + AutoResetWrapper
        num_envs=num_envs,
        num_timesteps=iterations * num_envs * unroll,
        episode_length=4,  # never reached: every step terminates
        output_dir="unused",
        ppo=PPOConfig(unroll_length=unroll, num_minibatches=2, num_epochs=4, **ppo),
        cenet=SMALL_CENET,
        networks=SMALL_NETWORKS,
    )


@pytest.fixture(scope="module")
def setup():
    """(networks, optimizer, fresh TrainingState) of the small networks on the bandit sizes."""
    config = bandit_config()
    networks = make_networks(config, SIZES, ACTION)
    optimizer = make_optimizer(config.ppo)
    init = jax.jit(functools.partial(init_training_state, networks, optimizer, SIZES))
    state = init(jax.random.PRNGKey(0))
    return networks, optimizer, state


# ---------------------------------------------------------------------------------------------
# 1. GAE by hand.

GAMMA, LAMBDA = 0.5, 0.5  # γλ = 1/4: the numbers below stay exact in binary
T, B = 5, 2
# Env 0 runs through the whole unroll and bootstraps from V(o_5) = 4.
# Env 1 is cut by the time limit at t = 1 (done, truncated), terminates at t = 3 (done, not
# truncated), and bootstraps from V(o_5) = 2 at the end.
REWARD = np.array([[1.0, 1.0], [0.0, 5.0], [2.0, 3.0], [1.0, 4.0], [0.0, 1.0]])  # [T, B]
VALUE = np.array([[0.5, 1.0], [1.0, 2.0], [0.0, 2.0], [2.0, 1.0], [1.0, 3.0]])  # V(o_t)
BOOTSTRAP = np.array([4.0, 2.0])  # V(o_T) of the last next-observation
DONE = np.array([[0, 0], [0, 1], [0, 0], [0, 1], [0, 0]], np.float32)
TRUNCATION = np.array([[0, 0], [0, 1], [0, 0], [0, 0], [0, 0]], np.float32)
# Worked out (δ_t = r_t + γ (1 - term_t) V_{t+1} - V_t, A_t = δ_t + γλ (1 - term_t) A_{t+1};
# a truncated step has δ = 0 and cuts the recursion: brax drops it, A = 0, v_s = V):
#   env 0: δ = [1, -1, 3, -0.5, 1]
#          A_4 = 1, A_3 = -0.5 + 1/4 = -0.25, A_2 = 3 - 0.25/4 = 2.9375,
#          A_1 = -1 + 2.9375/4 = -0.265625, A_0 = 1 - 0.265625/4 = 0.93359375
#   env 1: t=4: δ = 1 + 2/2 - 3 = -1 = A_4
#          t=3 (terminated): δ = 4 - 1 = 3, no bootstrap, no carry: A_3 = 3
#          t=2: δ = 3 + 1/2 - 2 = 1.5, A_2 = 1.5 + 3/4 = 2.25
#          t=1 (truncated): A_1 = 0
#          t=0: δ = 1 + 2/2 - 1 = 1 bootstraps from V(o_1) (same episode), A_0 = 1 + 0 = 1
EXPECTED_ADVANTAGE = np.array(
    [[0.93359375, 1.0], [-0.265625, 0.0], [2.9375, 2.25], [-0.25, 3.0], [1.0, -1.0]]
)
EXPECTED_RETURNS = EXPECTED_ADVANTAGE + VALUE  # v_s = A + V


def gae_by_hand(reward, value, bootstrap, done, truncation, gamma, lam):
    """brax's compute_gae as a plain loop over time: returns (v_s, v_s - V)."""
    advantage = np.zeros_like(reward)
    acc = np.zeros(reward.shape[1])
    for t in reversed(range(reward.shape[0])):
        next_value = value[t + 1] if t + 1 < reward.shape[0] else bootstrap
        termination = done[t] * (1.0 - truncation[t])
        delta = (reward[t] + gamma * (1.0 - termination) * next_value - value[t])
        delta = delta * (1.0 - truncation[t])
        acc = delta + gamma * lam * (1.0 - termination) * (1.0 - truncation[t]) * acc
        advantage[t] = acc
    return advantage + value, advantage


class FirstPrivileged(nn.Module):
    """A critic without parameters: V(o) = privileged[0], so the values are set by hand."""

    @nn.compact
    def __call__(self, obs, privileged):
        del obs
        return privileged[..., 0]


def hand_transition() -> types.Transition:
    """T x B transitions whose critic input privileged[0] is VALUE (next obs: VALUE shifted)."""
    def obs(value):  # [T, B] -> observation dict [T, B, ...]
        value = jnp.asarray(value, jnp.float32)
        zeros = lambda n: jnp.zeros(value.shape + (n,))  # noqa: E731
        return {
            "state": zeros(SIZES["state"]),
            "history": zeros(SIZES["history"]),
            "privileged": jnp.stack([value, jnp.zeros_like(value)], axis=-1),
            "velocity": zeros(SIZES["velocity"]),
            "q": zeros(SIZES["q"]),
        }

    next_value = np.concatenate([VALUE[1:], BOOTSTRAP[None]])
    return types.Transition(
        observation=obs(VALUE),
        action=jnp.zeros((T, B, ACTION)),
        reward=jnp.asarray(REWARD, jnp.float32),
        discount=jnp.asarray(1.0 - DONE),
        next_observation=obs(next_value),
        extras={
            "policy_extras": {
                "log_prob": jnp.zeros((T, B)),
                "loc": jnp.zeros((T, B, ACTION)),
                "scale": jnp.ones((T, B, ACTION)),
                "latent_noise": jnp.zeros((T, B, SMALL_CENET.latent_size)),
            },
            "state_extras": {"truncation": jnp.asarray(TRUNCATION)},
        },
    )


def test_hand_loop_matches_the_worked_numbers():
    returns, advantage = gae_by_hand(REWARD, VALUE, BOOTSTRAP, DONE, TRUNCATION, GAMMA, LAMBDA)
    np.testing.assert_allclose(advantage, EXPECTED_ADVANTAGE, rtol=0, atol=1e-12)
    np.testing.assert_allclose(returns, EXPECTED_RETURNS, rtol=0, atol=1e-12)


@pytest.mark.parametrize("normalize", [False, True])
def test_make_batch_gae_by_hand(setup, normalize):
    networks, _, state = setup
    networks = networks._replace(critic=FirstPrivileged())
    state = state.replace(params=state.params.replace(critic={}))
    ppo = PPOConfig(discount=GAMMA, gae_lambda=LAMBDA, normalize_advantage=normalize)
    # The fresh normaliser (mean 0, std 1) leaves the inputs as they are (|x| < obs_clip).
    np.testing.assert_array_equal(state.normalizer.mean["privileged"], 0.0)
    np.testing.assert_array_equal(state.normalizer.std["privileged"], 1.0)

    batch = update.make_batch(state, hand_transition(), networks, ppo)

    advantage = EXPECTED_ADVANTAGE
    if normalize:  # over all T x B samples; the truncated sample's 0 is one of them
        advantage = (advantage - advantage.mean()) / (advantage.std() + 1e-8)
    # Flattened [T, B] -> [T * B], time major.
    np.testing.assert_allclose(batch.advantage.reshape(T, B), advantage, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(batch.returns.reshape(T, B), EXPECTED_RETURNS, rtol=1e-6)
    np.testing.assert_allclose(batch.value.reshape(T, B), VALUE, rtol=1e-6)
    np.testing.assert_array_equal(batch.mask.reshape(T, B), 1.0 - DONE)
    if not normalize:
        # The signs that matter: a better-than-expected step has A > 0, a worse one A < 0.
        assert batch.advantage[2 * B + 0] > 0 and batch.advantage[4 * B + 1] < 0


# ---------------------------------------------------------------------------------------------
# 2 and 3. The surrogate's direction and its clip, on the real networks.

N = 4  # samples


@pytest.fixture(scope="module")
def samples(setup):
    """A Batch of N on-policy samples (log_prob = log π_old(a), ratio 1) with advantage 0."""
    networks, _, state = setup
    k = jax.random.split(jax.random.PRNGKey(3), 6)
    normal = lambda key, n: jax.random.normal(key, (N, n))  # noqa: E731
    obs, history = normal(k[0], SIZES["state"]), normal(k[1], SIZES["history"])
    noise = normal(k[2], SMALL_CENET.latent_size)
    (loc, scale), _ = rl2ac_policy.forward(
        networks.cenet, networks.actor, state.params.cenet, state.params.actor, obs, history,
        noise,
    )
    action = loc + scale * normal(k[3], ACTION)
    zeros = jnp.zeros(N)
    return losses.Batch(
        state=obs,
        history=history,
        privileged=normal(k[4], SIZES["privileged"]),
        targets=CENetTargets(
            velocity=jnp.zeros((N, 3)), q_next=jnp.zeros((N, 12)), obs_next=obs
        ),
        mask=jnp.ones(N),
        action=action,
        log_prob=networks.action_dist.log_prob((loc, scale), action),
        loc=loc,
        scale=scale,
        latent_noise=noise,
        advantage=zeros,
        returns=zeros,
        value=zeros,
    )


@pytest.fixture(scope="module")
def log_prob_fn(setup):
    """(params, batch) -> log π(batch.action) [N], z sampled with the batch's ε as in the loss."""
    networks = setup[0]

    @jax.jit
    def log_prob(params, batch):
        (loc, scale), _ = rl2ac_policy.forward(
            networks.cenet, networks.actor, params.cenet, params.actor, batch.state,
            batch.history, batch.latent_noise,
        )
        return networks.action_dist.log_prob((loc, scale), batch.action)

    return log_prob


@pytest.fixture(scope="module")
def step_fn(setup):
    """One real sgd_step (the default PPOConfig: entropy, value and CENet terms included)."""
    networks, optimizer, _ = setup
    return jax.jit(functools.partial(
        update.sgd_step, networks=networks, optimizer=optimizer, ppo=PPOConfig()
    ))


def test_samples_are_on_policy(setup, samples, log_prob_fn):
    np.testing.assert_allclose(log_prob_fn(setup[2].params, samples), samples.log_prob, atol=1e-5)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_one_step_moves_log_prob_with_the_advantage(setup, samples, log_prob_fn, step_fn, sign):
    """A_i = ±1 on sample i (0 on the others): the step makes a_i more (A > 0) or less likely.

    The other samples' A = 0 gives them no policy gradient; they keep one batch shape (one
    compile) and the step's other terms (value, entropy, CENet) act on all of them as usual.
    """
    state = setup[2]
    for i in range(N):
        advantage = sign * jax.nn.one_hot(i, N)
        (params, _), metrics = step_fn(
            (state.params, state.opt_state), samples.replace(advantage=advantage)
        )
        before = float(samples.log_prob[i])
        after = float(log_prob_fn(params, samples)[i])
        assert sign * (after - before) > 1e-3, (i, sign, before, after)
        # At ratio 1 the surrogate is -mean(A · ratio) = -A_i / N.
        np.testing.assert_allclose(metrics["loss/policy"], -sign / N, rtol=1e-5)


def test_one_step_on_a_mixed_batch(setup, samples, log_prob_fn, step_fn):
    """A = +1 on samples 0, 1 and -1 on 2, 3: the first become more likely than the others."""
    state = setup[2]
    advantage = jnp.array([1.0, 1.0, -1.0, -1.0])
    (params, _), _ = step_fn((state.params, state.opt_state), samples.replace(advantage=advantage))
    change = np.asarray(log_prob_fn(params, samples) - samples.log_prob)
    assert change[:2].mean() > change[2:].mean() + 1e-3, change
    assert np.sum(change * np.asarray(advantage)) > 0, change


@pytest.fixture(scope="module")
def policy_grad_fn(setup):
    """(params, batch) -> (loss/policy, its gradient w.r.t. all params)."""
    networks = setup[0]
    ppo = PPOConfig()

    def policy_loss(params, batch):
        return losses.loss(params, batch, networks, ppo)[1]["loss/policy"]

    return jax.jit(jax.value_and_grad(policy_loss))


def grad_norm(tree) -> float:
    return float(jnp.sqrt(sum(jnp.sum(jnp.square(x)) for x in jax.tree.leaves(tree))))


EPS = PPOConfig().clip_epsilon  # 0.2


@pytest.mark.parametrize(
    "ratio, advantage, clipped",
    [
        (1.5, 1.0, True),  # ratio > 1 + ε and A > 0: the clip holds the objective at (1 + ε) A
        (0.5, -1.0, True),  # ratio < 1 - ε and A < 0: held at (1 - ε) A
        (1.5, -1.0, False),  # the other sides are not clipped: the gradient pulls ratio back
        (0.5, 1.0, False),
        (1.1, 1.0, False),  # inside [1 - ε, 1 + ε]
    ],
)
def test_clip_gives_zero_policy_gradient(setup, samples, policy_grad_fn, ratio, advantage,
                                         clipped):
    state = setup[2]
    # log π_old = log π - log ratio, so π / π_old = ratio for every sample.
    batch = samples.replace(
        log_prob=samples.log_prob - np.log(ratio), advantage=jnp.full(N, advantage)
    )
    value, grads = policy_grad_fn(state.params, batch)
    objective = min(ratio * advantage, np.clip(ratio, 1 - EPS, 1 + EPS) * advantage)
    np.testing.assert_allclose(value, -objective, rtol=1e-4)
    actor_norm = grad_norm(grads.actor)
    if clipped:
        assert actor_norm == 0.0, actor_norm
    else:
        assert actor_norm > 1e-2, actor_norm
    # The actor sees the CENet through stop_gradient: the policy loss never trains it.
    assert grad_norm(grads.cenet) == 0.0 and grad_norm(grads.critic) == 0.0


# ---------------------------------------------------------------------------------------------
# 4. The real trainer on the bandit.

ITERATIONS = 20


@pytest.fixture(scope="module")
def bandit_run():
    """step/reward (the mean reward of each iteration's rollout) over ITERATIONS iterations."""
    trainer = loop.make_trainer(bandit_config(ITERATIONS), Bandit())
    progress = loop.run(trainer, loop.fresh_start(trainer))
    return np.array([p.metrics["step/reward"] for p in progress])


def test_trainer_improves_the_bandit_reward(bandit_run):
    rewards = bandit_run
    assert rewards.shape == (ITERATIONS,) and np.all(np.isfinite(rewards))
    # Iteration 1's rollout is the initial policy's: about -2 (μ ≈ 0, σ = 1), lower where the
    # random init puts μ away from 0. Training must close well over half of the gap to the
    # optimum 0; a trainer that climbs the wrong way goes below the start instead.
    initial, final = rewards[0], rewards[-3:].mean()
    assert initial < -1.5, rewards
    assert final > initial + 1.0, rewards
    assert final > -1.0, rewards
    # The climb is steady, not a lucky last iteration.
    assert rewards[10:].mean() > rewards[:10].mean() + 0.3, rewards


# ---------------------------------------------------------------------------------------------
# 5. The CENet's targets, the entropy bonus, the value clip and the adaptive learning rate, by hand.


def test_make_batch_takes_the_cenet_targets_from_the_right_observation(setup):
    """v_t from o_t; q_{t+1} (the q_r target) and o_{t+1} from the next observation: the two
    observations carry different q, velocity and state here."""
    networks, _, state = setup
    data = hand_transition()
    t = jnp.arange(T, dtype=jnp.float32)[:, None, None] * jnp.ones((1, B, 1))
    obs = {**data.observation, "q": 0.1 + 0.01 * t * jnp.ones(12), "velocity": 0.3 + t * jnp.ones(3),
           "state": -0.2 * jnp.ones(SIZES["state"]) + 0.0 * t}
    nxt = {**data.next_observation, "q": 0.7 + 0.01 * t * jnp.ones(12), "velocity": -0.4 + t * jnp.ones(3),
           "state": 0.5 + t * jnp.ones(SIZES["state"])}
    batch = update.make_batch(state, data._replace(observation=obs, next_observation=nxt), networks, PPOConfig())
    np.testing.assert_allclose(batch.targets.q_next, np.asarray(nxt["q"]).reshape(T * B, 12))
    np.testing.assert_allclose(batch.targets.velocity, np.asarray(obs["velocity"]).reshape(T * B, 3))
    # the fresh normaliser (mean 0, std 1), |o_{t+1}| < obs_clip 10: o_{t+1} as it is
    np.testing.assert_allclose(batch.targets.obs_next, np.asarray(nxt["state"]).reshape(T * B, -1),
                               rtol=1e-6)


def test_the_entropy_bonus_lowers_the_loss_and_the_value_loss_is_clipped(setup, samples):
    """L = ... - c_e H: with only the entropy term weighted, L = -H (< 0 for std 1 Gaussians).
    Value clip by hand: V_old = V - 1, returns V + 0.5, clip 0.2: unclipped (V - R)^2 = 0.25,
    clipped (V_old + 0.2 - R)^2 = 1.3^2 = 1.69; rsl_rl takes the larger."""
    networks, _, state = setup
    only_entropy = PPOConfig(entropy_coef=1.0, value_loss_coef=0.0, cenet_loss_coef=0.0)
    total, m = losses.loss(state.params, samples, networks, only_entropy)  # advantage 0: no policy loss
    assert float(m["loss/entropy"]) > 0
    np.testing.assert_allclose(float(total), -float(m["loss/entropy"]), rtol=1e-6)
    v = networks.critic.apply(state.params.critic, samples.state, samples.privileged)
    batch = samples.replace(value=v - 1.0, returns=v + 0.5)
    _, m = losses.loss(state.params, batch, networks, PPOConfig(clip_epsilon=0.2))
    np.testing.assert_allclose(float(m["loss/value"]), 1.69, rtol=1e-5)
    _, m = losses.loss(state.params, batch, networks, PPOConfig(clip_epsilon=0.2, clip_value_loss=False))
    np.testing.assert_allclose(float(m["loss/value"]), 0.25, rtol=1e-5)


def test_adaptive_learning_rate_by_hand(setup):
    """rsl_rl: lr / 1.5 when KL > 2 desired_kl, x 1.5 when KL < desired_kl / 2, else kept;
    within [1e-5, 1e-2]."""
    _, _, state = setup
    ppo = PPOConfig(desired_kl=0.01)

    def lr_after(lr, kl):
        opt = state.opt_state._replace(hyperparams={**state.opt_state.hyperparams, "learning_rate": jnp.float32(lr)})
        return float(update._adapt_learning_rate(opt, jnp.float32(kl), ppo).hyperparams["learning_rate"])

    np.testing.assert_allclose(lr_after(1e-3, 0.03), 1e-3 / 1.5, rtol=1e-6)  # KL 0.03 > 0.02
    np.testing.assert_allclose(lr_after(1e-3, 0.001), 1.5e-3, rtol=1e-6)  # KL 0.001 < 0.005
    np.testing.assert_allclose(lr_after(1e-3, 0.01), 1e-3, rtol=1e-6)  # in between: kept
    np.testing.assert_allclose(lr_after(1e-3, 0.02), 1e-3, rtol=1e-6)  # the bounds themselves: kept
    np.testing.assert_allclose(lr_after(1e-3, 0.005), 1e-3, rtol=1e-6)
    np.testing.assert_allclose(lr_after(1.2e-5, 1.0), 1e-5, rtol=1e-6)  # floor
    np.testing.assert_allclose(lr_after(9e-3, 0.0), 1e-2, rtol=1e-6)  # ceiling
