"""S3's coarse-dynamics model and the dispersion-based intrinsic reward (SPEC 4).

The manager of the two-level hierarchy acts every ``c`` environment steps. Over one
such macro step the worker, driven by subgoal ``g_t``, takes the agent from ``s_t`` to
``s_{t+c}``; the law of ``s_{t+c}`` given ``(s_t, g_t)`` is the paper's *c-step terminal
state distribution* (TSD). S3 models it with a Mixture Density Network (MDN)

    p_hat(s_{t+c} | s_t, g_t) = sum_k alpha_k N(mu_k, Sigma_k),

reduces it to its overall covariance Sigma_mix (within-mode plus between-mode parts),
measures a dispersion Psi of it, and turns Psi into a shaping potential
``Phi = -beta * Psi`` for potential-based reward shaping (PBRS) of the manager's reward.

Conventions (SPEC 4 default): the MDN predicts the *displacement*
``s_{t+c}[:goal_dims] - s_t[:goal_dims]``, which has the same covariance as
``s_{t+c}[:goal_dims]`` given ``s_t`` but is better conditioned. The relative subgoal
``g_t`` lives in the same displacement space, so the "miss" of a macro step is
``X - g_t`` with ``X`` the predicted displacement.

Everything here is pure JAX and jit/vmap-able. Structural settings (component count,
output size, number of CVaR samples, the dispersion *name* in :func:`dispersion`) are
Python values; hyperparameters (beta, learning rate, CVaR alpha, discount, the
dispersion *index* in :func:`select_dispersion`) may be traced, so a vmapped population
of agents can differ in them.
"""

from __future__ import annotations

from typing import NamedTuple

import distrax
import flax.linen as nn
import flax.struct
import jax
import jax.numpy as jnp
import optax

Array = jax.Array

# --------------------------------------------------------------------------------------
# Names of the choices (dispersion, shaping, MDN target, beta schedule)
# --------------------------------------------------------------------------------------

DISPERSIONS: tuple[str, ...] = ("trace", "logdet", "max_eig", "miss_sq", "cvar")
"""The selectable dispersion metrics Psi, in the order of :func:`dispersion_all`'s last axis.

- ``trace``: total variance tr(Sigma_mix) (the paper's default, Algorithm 1).
- ``logdet``: generalised variance log det(Sigma_mix).
- ``max_eig``: largest eigenvalue (spectral radius) of Sigma_mix.
- ``miss_sq``: mean squared miss-distance E||X - g||^2 = tr(Sigma_mix) + ||mu_mix - g||^2.
- ``cvar``: CVaR_alpha of the miss-distance ||X - g|| (mean of its worst alpha fraction).
"""

SHAPINGS: tuple[str, ...] = ("pbrs", "penalty")
"""How the potential enters the manager reward (:func:`shaped_reward`).

- ``pbrs``: potential-based shaping r~ = r_ext + gamma Phi_t - Phi_{t-c} (the paper, SPEC 4).
- ``penalty``: r~ = r_ext + Phi_t = r_ext - beta Psi(s_{t-c}, g_{t-c}), a plain dispersion
  penalty on the subgoal just executed. Not policy-invariant; an option of this project
  (see ``docs/results.md``, "Why S3 tracks HRAC").
"""

MDN_TARGETS: tuple[str, ...] = ("goal", "state")
"""What the MDN predicts (``TrainConfig.mdn_target``, static: it sets the output size D).

- ``goal``: the displacement of the goal dimensions s_{t+c}[:gd] - s_t[:gd] (SPEC 4's
  default; the space the subgoal lives in).
- ``state``: the displacement of the whole observation s_{t+c} - s_t (SPEC 4: "the full
  state is an option"). ``trace``, ``logdet`` and ``max_eig`` then measure the whole
  state's spread (joint angles and velocities included, in their own units); the
  miss-based ``miss_sq`` and ``cvar`` compare the goal dimensions with the subgoal.
"""

BETA_SCHEDULES: tuple[str, ...] = ("constant", "linear")
"""Schedules for the intrinsic weight beta_t accepted by :func:`beta_schedule`."""

SCALE_FLOOR: float = 1e-3
"""Lower bound added to the softplus of the Cholesky diagonal. Every component's
covariance L L^T is then SPD with det >= SCALE_FLOOR**(2D), so component
log-likelihoods stay finite. It bounds the determinant only, not each eigenvalue: an
off-diagonal L entry can still make one eigenvalue smaller than SCALE_FLOOR**2."""

DEFAULT_CVAR_ALPHA: float = 0.1
DEFAULT_CVAR_SAMPLES: int = 64


def shaping_index(name: str) -> int:
    """Position of shaping ``name`` in :data:`SHAPINGS` (the traced ``Hyper.shaping``).

    Raises:
        ValueError: if ``name`` is not one of :data:`SHAPINGS`.
    """
    if name not in SHAPINGS:
        raise ValueError(f"unknown shaping {name!r}; valid ones are {', '.join(SHAPINGS)}")
    return SHAPINGS.index(name)


def dispersion_index(name: str) -> int:
    """Position of dispersion ``name`` in :data:`DISPERSIONS` (for :func:`select_dispersion`).

    Raises:
        ValueError: if ``name`` is not one of :data:`DISPERSIONS`.
    """
    try:
        return DISPERSIONS.index(name)
    except ValueError:
        raise ValueError(
            f"unknown dispersion {name!r}; valid ones are {', '.join(DISPERSIONS)}"
        ) from None


# --------------------------------------------------------------------------------------
# The mixture density network
# --------------------------------------------------------------------------------------


class MixtureParams(NamedTuple):
    """Parameters of a K-component full-covariance Gaussian mixture over R^D.

    Attributes:
        logits: ``[..., K]`` unnormalised log mixture weights (alpha = softmax(logits)).
        means: ``[..., K, D]`` component means mu_k.
        scale_tril: ``[..., K, D, D]`` lower-triangular Cholesky factors L_k with positive
            diagonal; Sigma_k = L_k L_k^T.
    """

    logits: Array
    means: Array
    scale_tril: Array


class MDN(nn.Module):
    """Mixture Density Network p_hat(s_{t+c} | s_t, g_t) (Bishop 1994) with full covariances.

    An MLP trunk (ReLU) maps the input features to three linear heads: the mixture
    logits, the K means, and the K*D(D+1)/2 entries of each component's Cholesky factor.
    The Cholesky diagonal goes through ``softplus(.) + SCALE_FLOOR`` so every Sigma_k is
    symmetric positive definite.

    Attributes:
        num_components: K, the number of Gaussian components (terminal "modes").
        out_dim: D, the size of the predicted quantity (goal_dims for the displacement).
        hidden: widths of the ReLU trunk.
    """

    num_components: int
    out_dim: int
    hidden: tuple[int, ...] = (256, 256)

    @nn.compact
    def __call__(self, features: Array) -> MixtureParams:
        """Map features ``[..., F]`` to :class:`MixtureParams` with batch shape ``[...]``."""
        k, d = self.num_components, self.out_dim
        x = features
        for width in self.hidden:
            x = nn.relu(nn.Dense(width)(x))
        logits = nn.Dense(k, name="logits")(x)
        means = nn.Dense(k * d, name="means")(x).reshape(x.shape[:-1] + (k, d))
        n_tril = d * (d + 1) // 2
        raw = nn.Dense(k * n_tril, name="scale")(x).reshape(x.shape[:-1] + (k, n_tril))
        return MixtureParams(logits, means, _fill_scale_tril(raw, d))


def _fill_scale_tril(raw: Array, d: int) -> Array:
    """Pack ``[..., d(d+1)/2]`` raw values into lower-triangular ``[..., d, d]`` factors.

    The diagonal is ``softplus(raw_diag) + SCALE_FLOOR`` (strictly positive), the strict
    lower triangle is ``raw`` as is, the upper triangle is zero.
    """
    rows, cols = jnp.tril_indices(d)
    tril = jnp.zeros(raw.shape[:-1] + (d, d), raw.dtype).at[..., rows, cols].set(raw)
    diag = jnp.diagonal(tril, axis1=-2, axis2=-1)
    eye = jnp.eye(d, dtype=raw.dtype)
    pos_diag = jax.nn.softplus(diag) + SCALE_FLOOR
    return tril * (1.0 - eye) + pos_diag[..., :, None] * eye


def mdn_input(obs: Array, subgoal: Array) -> Array:
    """MDN input features: the manager-time state s_t concatenated with relative subgoal g_t.

    Args:
        obs: ``[..., obs_dim]`` the state s_t at the manager step.
        subgoal: ``[..., goal_dims]`` the relative subgoal g_t issued at s_t.
    Returns:
        ``[..., obs_dim + goal_dims]``.
    """
    return jnp.concatenate([obs, subgoal], axis=-1)


def mdn_target(obs_t: Array, obs_tc: Array, dims: int) -> Array:
    """MDN regression target: the macro-step displacement s_{t+c}[:dims] - s_t[:dims].

    Args:
        obs_t: ``[..., obs_dim]`` state when the subgoal was issued.
        obs_tc: ``[..., obs_dim]`` state c steps later.
        dims: leading dimensions predicted: the goal dimensions (SPEC 4's default) or
            ``obs_dim`` (the full state; see :data:`MDN_TARGETS`).
    Returns:
        ``[..., dims]``.
    """
    return obs_tc[..., :dims] - obs_t[..., :dims]


def marginal(params: MixtureParams, dims: int) -> MixtureParams:
    """The mixture's marginal over its first ``dims`` dimensions (exact).

    Each Gaussian component's marginal keeps the mean's and the Cholesky factor's leading
    block: Sigma[:d, :d] = L[:d, :d] L[:d, :d]^T because L is lower triangular. The
    weights are unchanged. Used to read goal-space moments off a full-state MDN.
    """
    return MixtureParams(params.logits, params.means[..., :dims],
                         params.scale_tril[..., :dims, :dims])


def mixture_distribution(params: MixtureParams) -> distrax.MixtureSameFamily:
    """The Gaussian mixture described by ``params`` as a distrax distribution.

    Batch shape ``[...]``, event shape ``[D]``.
    """
    return distrax.MixtureSameFamily(
        mixture_distribution=distrax.Categorical(logits=params.logits),
        components_distribution=distrax.MultivariateNormalTri(
            loc=params.means, scale_tri=params.scale_tril
        ),
    )


# --------------------------------------------------------------------------------------
# Mixture moments and dispersion metrics
# --------------------------------------------------------------------------------------


def mixture_moments(weights: Array, means: Array, covariances: Array) -> tuple[Array, Array]:
    """Mean and covariance of a Gaussian mixture (law of total covariance).

    mu = sum_k a_k mu_k and
    Sigma_mix = sum_k a_k Sigma_k  (within-mode)  +  sum_k a_k (mu_k - mu)(mu_k - mu)^T
    (between-mode), as in the paper's Sigma_mix equation.

    Args:
        weights: ``[..., K]`` mixture weights a_k (non-negative, summing to 1).
        means: ``[..., K, D]`` component means mu_k.
        covariances: ``[..., K, D, D]`` component covariances Sigma_k.
    Returns:
        ``(mean [..., D], covariance [..., D, D])``.
    """
    mean = jnp.einsum("...k,...kd->...d", weights, means)
    centred = means - mean[..., None, :]
    within = jnp.einsum("...k,...kij->...ij", weights, covariances)
    between = jnp.einsum("...k,...ki,...kj->...ij", weights, centred, centred)
    return mean, within + between


def component_covariances(scale_tril: Array) -> Array:
    """Sigma_k = L_k L_k^T from Cholesky factors ``[..., K, D, D]``."""
    return scale_tril @ jnp.swapaxes(scale_tril, -1, -2)


def predictive_moments(params: MixtureParams) -> tuple[Array, Array]:
    """``(mu_mix [..., D], Sigma_mix [..., D, D])`` of the MDN's predictive mixture."""
    weights = jax.nn.softmax(params.logits, axis=-1)
    return mixture_moments(weights, params.means, component_covariances(params.scale_tril))


def dispersion_trace(cov: Array) -> Array:
    """Total variance tr(Sigma) ``[...]``."""
    return jnp.trace(cov, axis1=-2, axis2=-1)


def dispersion_logdet(cov: Array) -> Array:
    """Generalised variance log det(Sigma) ``[...]`` of the SPD Sigma.

    Computed as the sum of log-eigenvalues, each floored at SCALE_FLOOR**2, so float32
    round-off on a nearly singular Sigma gives a large negative number rather than NaN
    (as a Cholesky or LU route could). The floor is a numerical guard, not a bound the
    MDN guarantees (see :data:`SCALE_FLOOR`): for a mixture whose components are strongly
    correlated it can raise log det slightly above the exact value.
    """
    eig = jnp.linalg.eigvalsh(cov)
    return jnp.sum(jnp.log(jnp.maximum(eig, SCALE_FLOOR**2)), axis=-1)


def dispersion_max_eig(cov: Array) -> Array:
    """Largest eigenvalue (spectral radius) of the symmetric Sigma ``[...]``."""
    return jnp.linalg.eigvalsh(cov)[..., -1]


def dispersion_miss_sq(mean: Array, cov: Array, subgoal: Array) -> Array:
    """Mean squared miss-distance E||X - g||^2 = tr(Sigma) + ||mu - g||^2 (exact for any law).

    Only the first ``subgoal.shape[-1]`` dimensions of X are compared with g (all of them
    under the default displacement target).
    """
    gd = subgoal.shape[-1]
    miss = mean[..., :gd] - subgoal
    return dispersion_trace(cov[..., :gd, :gd]) + jnp.sum(miss**2, axis=-1)


def cvar_upper(values: Array, alpha: Array | float) -> Array:
    """CVaR_alpha of the empirical law of ``values [..., N]``: mean of its worst alpha share.

    With the values sorted in decreasing order, sample i gets weight
    ``clip(alpha*N - i, 0, 1) / (alpha*N)``: the top floor(alpha*N) samples count fully and
    the next one fractionally, which is the exact CVaR (expected shortfall) of the
    empirical distribution and stays differentiable/traceable in ``alpha``.
    """
    n = values.shape[-1]
    ordered = -jnp.sort(-values, axis=-1)  # decreasing
    mass = jnp.clip(jnp.asarray(alpha, values.dtype) * n, 1.0, n)
    weights = jnp.clip(mass - jnp.arange(n, dtype=values.dtype), 0.0, 1.0)
    return jnp.sum(ordered * weights, axis=-1) / mass


def mixture_sample(key: Array, params: MixtureParams, num_samples: int) -> Array:
    """Draw ``num_samples`` points from the mixture: ``[num_samples, ..., D]``.

    Same law as ``mixture_distribution(params).sample``: component k ~ Categorical(alpha),
    then mu_k + L_k eps with eps ~ N(0, I). Written directly (one categorical draw, one
    gather, one mat-vec) because it compiles several times faster than the distrax/TFP
    path, which matters inside the big training jit.
    """
    k_comp, k_eps = jax.random.split(key)
    batch = params.logits.shape[:-1]
    d = params.means.shape[-1]
    comp = jax.random.categorical(k_comp, params.logits, shape=(num_samples,) + batch)
    idx = comp[..., None, None]  # [N, ..., 1, 1]
    mean = jnp.take_along_axis(params.means[None], idx, axis=-2)[..., 0, :]
    tril = jnp.take_along_axis(params.scale_tril[None], idx[..., None], axis=-3)[..., 0, :, :]
    eps = jax.random.normal(k_eps, (num_samples,) + batch + (d,), params.means.dtype)
    return mean + jnp.einsum("...ij,...j->...i", tril, eps)


def dispersion_cvar(
    params: MixtureParams,
    subgoal: Array,
    key: Array,
    cvar_alpha: Array | float = DEFAULT_CVAR_ALPHA,
    cvar_samples: int = DEFAULT_CVAR_SAMPLES,
) -> Array:
    """CVaR_alpha of the miss-distance ||X - g|| with X drawn from the MDN mixture itself.

    Monte Carlo with a static number ``cvar_samples`` of draws per batch element
    (:func:`mixture_sample`); the estimator is the empirical CVaR of :func:`cvar_upper`
    (consistent, biased low for small samples). Returns ``[...]``.
    """
    samples = mixture_sample(key, params, cvar_samples)
    gd = subgoal.shape[-1]
    miss = jnp.linalg.norm(samples[..., :gd] - subgoal, axis=-1)  # [N, ...]
    return cvar_upper(jnp.moveaxis(miss, 0, -1), cvar_alpha)


def dispersion_all(
    params: MixtureParams,
    subgoal: Array,
    key: Array,
    cvar_alpha: Array | float = DEFAULT_CVAR_ALPHA,
    cvar_samples: int = DEFAULT_CVAR_SAMPLES,
) -> Array:
    """All five dispersions of the predictive mixture, stacked in :data:`DISPERSIONS` order.

    Computing all of them lets a traced per-agent integer pick one with
    :func:`select_dispersion` inside a vmapped population (the cost is a DxD eigen- and
    Cholesky decomposition plus ``cvar_samples`` draws, small next to the MDN forward pass).

    Args:
        params: MDN output, batch shape ``[...]``.
        subgoal: ``[..., goal_dims]`` relative subgoal g (the displacement it asks for).
        key: PRNG key for the CVaR Monte Carlo.
        cvar_alpha: tail fraction of the CVaR (may be traced).
        cvar_samples: static number of Monte Carlo draws.
    Returns:
        ``[..., 5]``.
    """
    mean, cov = predictive_moments(params)
    return jnp.stack(
        [
            dispersion_trace(cov),
            dispersion_logdet(cov),
            dispersion_max_eig(cov),
            dispersion_miss_sq(mean, cov, subgoal),
            dispersion_cvar(params, subgoal, key, cvar_alpha, cvar_samples),
        ],
        axis=-1,
    )


def select_dispersion(values: Array, index: Array | int) -> Array:
    """Pick dispersion number ``index`` (see :func:`dispersion_index`) from ``values [..., 5]``.

    ``index`` may be a traced integer scalar (e.g. one per vmapped population member).
    """
    return jnp.take(values, jnp.asarray(index), axis=-1)


def dispersion(
    name: str,
    params: MixtureParams,
    subgoal: Array | None = None,
    key: Array | None = None,
    cvar_alpha: Array | float = DEFAULT_CVAR_ALPHA,
    cvar_samples: int = DEFAULT_CVAR_SAMPLES,
) -> Array:
    """Dispersion Psi called ``name`` (static) of the predictive mixture, shape ``[...]``.

    ``subgoal`` is needed for ``miss_sq`` and ``cvar``; ``key`` for ``cvar``.
    """
    dispersion_index(name)  # validates
    if name != "cvar":
        return dispersion_of_moments(name, *predictive_moments(params), subgoal)
    if subgoal is None:
        raise ValueError(f"dispersion {name!r} needs the subgoal")
    if key is None:
        raise ValueError("dispersion 'cvar' needs a PRNG key")
    return dispersion_cvar(params, subgoal, key, cvar_alpha, cvar_samples)


def dispersion_of_moments(name: str, mean: Array, cov: Array,
                          subgoal: Array | None = None) -> Array:
    """Dispersion Psi called ``name`` from the mixture's moments alone, shape ``[...]``:
    every one but ``cvar``, which needs the components. What an evaluation record keeps
    (``pred_mean``, ``pred_cov``) is enough for it (``s3jax.tables.posture_dispersion``).

    Raises:
        ValueError: for an unknown name, ``cvar``, or ``miss_sq`` without the subgoal.
    """
    dispersion_index(name)  # validates
    if name == "trace":
        return dispersion_trace(cov)
    if name == "logdet":
        return dispersion_logdet(cov)
    if name == "max_eig":
        return dispersion_max_eig(cov)
    if name == "cvar":
        raise ValueError("dispersion 'cvar' needs the mixture's components, not its moments")
    if subgoal is None:
        raise ValueError(f"dispersion {name!r} needs the subgoal")
    return dispersion_miss_sq(mean, cov, subgoal)


# --------------------------------------------------------------------------------------
# Potential-based shaping
# --------------------------------------------------------------------------------------


def potential(beta: Array | float, psi: Array) -> Array:
    """Shaping potential Phi = -beta * Psi (low dispersion = high potential).

    Exactly 0 where beta == 0 (HIRO, HRAC, S3 before warm-up), whatever Psi is: an
    untrained or diverged MDN's inf/NaN dispersion must not reach those agents' rewards.
    """
    beta = jnp.asarray(beta)
    return jnp.where(beta > 0, -beta * psi, 0.0)


def shaped_reward(
    extrinsic: Array,
    potential_next: Array,
    potential_prev: Array,
    gamma: Array | float,
    use_gamma: Array | bool | float,
    shaping: Array | int = 0,
) -> Array:
    """Manager reward: r~ = r_ext + (gamma if use_gamma else 1) * Phi_t - Phi_{t-c} (PBRS).

    Paper indexing (Algorithm 1): at a manager step t (a multiple of c) the transition
    (s_{t-c}, g_{t-c}, r~, s_t) is stored with

        Phi_t = -beta_t * Psi(Sigma_mix(. | s_{t-c}, g_{t-c})),   Phi_0 = 0 at episode start,

    i.e. ``potential_next`` is Phi_t computed from the MDN at the transition's own
    (s_{t-c}, g_{t-c}) and ``potential_prev`` is the previous manager step's Phi_{t-c}.
    ``extrinsic`` is the manager's extrinsic reward over steps t-c+1..t. Algorithm 1
    omits gamma (``use_gamma`` off); Ng et al.'s policy-invariance form uses it
    (SPEC 4: a setting). ``use_gamma`` may be a traced bool or 0/1 float.

    ``shaping`` is an index into :data:`SHAPINGS` (may be traced): 0 is the PBRS above;
    1 (``penalty``) is r_ext + Phi_t, ignoring ``potential_prev`` and ``use_gamma``.
    """
    discount = jnp.where(jnp.asarray(use_gamma).astype(bool), gamma, 1.0)
    pbrs = extrinsic + discount * potential_next - potential_prev
    return jnp.where(jnp.asarray(shaping) == SHAPINGS.index("penalty"),
                     extrinsic + potential_next, pbrs)


def beta_schedule(
    step: Array | int,
    beta: Array | float,
    warmup_steps: Array | int = 0,
    kind: str | int | Array = "constant",
) -> Array:
    """Intrinsic weight beta_t at environment step ``step``.

    - ``constant`` (index 0, default): beta.
    - ``linear`` (index 1): linear warm-up from 0 to beta over ``warmup_steps`` env steps,
      then beta (``warmup_steps <= 0`` means no warm-up).

    ``step``, ``beta`` and ``warmup_steps`` may be traced; ``kind`` is a name from
    :data:`BETA_SCHEDULES` or its (possibly traced) integer index.
    """
    if isinstance(kind, str):
        if kind not in BETA_SCHEDULES:
            raise ValueError(
                f"unknown beta schedule {kind!r}; valid ones are {', '.join(BETA_SCHEDULES)}"
            )
        kind = BETA_SCHEDULES.index(kind)
    beta = jnp.asarray(beta, jnp.float32)
    step = jnp.asarray(step, jnp.float32)
    warmup = jnp.asarray(warmup_steps, jnp.float32)
    frac = jnp.where(warmup > 0, jnp.clip(step / jnp.maximum(warmup, 1.0), 0.0, 1.0), 1.0)
    return jnp.where(jnp.asarray(kind) == 1, beta * frac, beta)


# --------------------------------------------------------------------------------------
# MDN training (maximum likelihood, Adam with a traced learning rate)
# --------------------------------------------------------------------------------------


class MDNState(flax.struct.PyTreeNode):
    """Trainable state of the MDN: flax params, Adam moments and the update counter."""

    params: dict
    opt_state: optax.OptState
    step: Array


def _adam() -> optax.GradientTransformation:
    """Adam's moment scaling without the learning rate (applied, traced, in mdn_update)."""
    return optax.scale_by_adam()


def init_mdn(key: Array, mdn: MDN, input_dim: int) -> MDNState:
    """Initialise MDN parameters for ``input_dim`` features and a fresh Adam state."""
    params = mdn.init(key, jnp.zeros((1, input_dim), jnp.float32))
    return MDNState(params=params, opt_state=_adam().init(params), step=jnp.zeros((), jnp.int32))


def mdn_nll(params: dict, mdn: MDN, inputs: Array, targets: Array) -> Array:
    """Mean negative log-likelihood of ``targets [B, D]`` under the MDN at ``inputs [B, F]``."""
    dist = mixture_distribution(mdn.apply(params, inputs))
    return -jnp.mean(dist.log_prob(targets))


def mdn_update(
    mdn: MDN, state: MDNState, inputs: Array, targets: Array, lr: Array | float
) -> tuple[MDNState, Array]:
    """One Adam step on the mean NLL (maximum likelihood, SPEC 4: every manager step).

    The learning rate is applied outside optax, so ``lr`` may be traced and the update
    vmaps over a population of learning rates (and of states).

    Returns:
        ``(new_state, nll)`` with ``nll`` the loss before the step.
    """
    nll, grads = jax.value_and_grad(mdn_nll)(state.params, mdn, inputs, targets)
    updates, opt_state = _adam().update(grads, state.opt_state, state.params)
    lr = jnp.asarray(lr)
    params = jax.tree_util.tree_map(lambda p, u: p - lr.astype(p.dtype) * u, state.params, updates)
    return state.replace(params=params, opt_state=opt_state, step=state.step + 1), nll


__all__ = [
    "BETA_SCHEDULES",
    "DISPERSIONS",
    "MDN",
    "MDN_TARGETS",
    "MDNState",
    "MixtureParams",
    "SCALE_FLOOR",
    "SHAPINGS",
    "beta_schedule",
    "component_covariances",
    "cvar_upper",
    "dispersion",
    "dispersion_all",
    "dispersion_cvar",
    "dispersion_index",
    "dispersion_logdet",
    "dispersion_max_eig",
    "dispersion_miss_sq",
    "dispersion_of_moments",
    "dispersion_trace",
    "init_mdn",
    "marginal",
    "mdn_input",
    "mdn_nll",
    "mdn_target",
    "mdn_update",
    "mixture_distribution",
    "mixture_moments",
    "mixture_sample",
    "potential",
    "predictive_moments",
    "select_dispersion",
    "shaped_reward",
    "shaping_index",
]
