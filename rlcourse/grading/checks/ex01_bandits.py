"""Exercise 01: multi-armed bandits.

The student writes, for one bandit (1-D arrays of length k):

* ``epsilon_greedy(Q, epsilon, rng)``: the arm to pull, random with probability epsilon,
  else greedy with ties broken at random (S&B section 2.4's box);
* ``update_estimate(Q, N, action, reward)``: the incremental sample average, in place
  (``N[a] += 1; Q[a] += (R - Q[a]) / N[a]``, S&B eq. 2.3);
* ``ucb_scores(Q, N, t, c)``: ``Q + c sqrt(ln t / N)`` with +inf for untried arms (eq. 2.10);
* ``thompson_step(alpha, beta, pull, rng)``: one step of Beta-Bernoulli Thompson sampling:
  draw, choose, pull, update the chosen arm's alpha or beta in place; return (arm, reward);
* ``run_testbed(q_star, agent, param, steps, seed)``: the experiment: the student's own
  epsilon-greedy or UCB agent (built from the pieces above) on each of the bandits whose
  true values are the rows of ``q_star``, rewards ``N(q*(a), 1)``, every random number from
  ``np.random.default_rng(seed)``; returns the average reward and the fraction of runs that
  chose an optimal arm at each step (S&B Figures 2.2 and 2.4 at a small scale). Its
  outcome is compared with the library's vectorised testbed on the same bandits, 20
  replicas each, within 4.5 standard errors.

Statistical checks use fixed seeds and tolerances of several standard errors, so they are
deterministic for a given student function and pass for every correct one in practice.
"""

import functools
import math

import numpy as np

from rlcourse import bandits
from rlcourse.grading.core import Exercise, expect, expect_close
from rlcourse.grading.fixtures import Fixture

EXERCISE = Exercise("01_bandits", "Multi-armed bandits")
EXERCISE.library_equivalents("01.epsilon_greedy", "rlcourse.policies.epsilon_greedy",
                             "rlcourse.policies.greedy", "rlcourse.bandits.EpsilonGreedy.act",
                             "rlcourse.bandits.EpsilonGreedyAgent.select_arm")
EXERCISE.library_equivalents("01.update_estimate", "rlcourse.bandits.EpsilonGreedy.update",
                             "rlcourse.bandits.EpsilonGreedyAgent.update")
EXERCISE.library_equivalents("01.ucb_scores", "rlcourse.policies.ucb",
                             "rlcourse.bandits.UCB.act", "rlcourse.bandits.UCB1Agent.select_arm")
EXERCISE.library_equivalents("01.thompson_step", "rlcourse.bandits.BernoulliThompson.act",
                             "rlcourse.bandits.ThompsonSamplingAgent.select_arm")
EXERCISE.library_equivalents("01.run_testbed", "rlcourse.bandits.simulate",
                             "rlcourse.bandits.play")


def _show(value):
    """A value as the student would write it (3, not np.int64(3))."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        return f"{value + 0.0:.6g}"
    return repr(value)


def _state(rng):
    return repr(rng.bit_generator.state)


def _expect_seeded(arms, seed, what, fix):
    """CheckFailed unless ``arms(rng)`` draws from rng and repeats for the same seed."""
    def sequence():
        rng = np.random.default_rng(seed)
        before = _state(rng)
        return arms(rng), _state(rng) != before

    (first, used), (second, _) = sequence(), sequence()
    expect(used, f"{what} never drew a number from the generator rng you were given: {fix}")
    expect(first == second, f"two runs with rng = np.random.default_rng({seed}) chose "
           f"different arms: {fix}")


def _as_arm(value, k, what):
    expect(isinstance(value, (int, np.integer)) and not isinstance(value, bool),
           f"{what}: return the arm as a whole number (int), got {_show(value)} "
           f"of type {type(value).__name__}")
    expect(0 <= value < k, f"{what}: arm {value} does not exist; arms are 0 .. {k - 1}")
    return int(value)


# --- epsilon_greedy -----------------------------------------------------------------------------

def _choices(epsilon_greedy, Q, epsilon, n, seed, what):
    rng = np.random.default_rng(seed)
    Q = np.asarray(Q, dtype=float)
    counts = np.zeros(len(Q), dtype=int)
    for _ in range(n):
        before = Q.copy()
        counts[_as_arm(epsilon_greedy(Q, epsilon, rng), len(Q), what)] += 1
        expect(np.array_equal(Q, before), f"{what}: epsilon_greedy changed Q; only read it")
    return counts


@EXERCISE.check("01.epsilon_greedy", points=1)
def picks_the_greedy_arm_when_epsilon_is_zero(epsilon_greedy):
    """with epsilon = 0 it always picks the arm with the largest estimate"""
    Q = [0.2, 1.5, -0.3, 0.9]
    counts = _choices(epsilon_greedy, Q, 0.0, 30, 0, "Q = [0.2, 1.5, -0.3, 0.9], epsilon = 0")
    expect(counts[1] == 30, f"with epsilon = 0 and Q = {Q} the greedy arm is 1, but you chose "
           f"arms {np.flatnonzero(counts).tolist()} (counts {counts.tolist()}); hint: np.argmax")


def _check_ties(epsilon_greedy, Q, seed, n=60):
    Q = np.asarray(Q, dtype=float)
    tied = np.flatnonzero(Q == Q.max())
    what = f"Q = {Q.tolist()}, epsilon = 0"
    counts = _choices(epsilon_greedy, Q, 0.0, n, seed, what)
    others = [int(a) for a in np.flatnonzero(counts) if a not in tied]
    expect(not others, f"{what}: arms {tied.tolist()} share the largest estimate, but you also "
           f"chose arm(s) {others} (counts {counts.tolist()})")
    chosen = np.flatnonzero(counts).tolist()
    # with n calls a fair choice misses one of the tied arms with probability below 1e-5
    expect(len(chosen) == len(tied),
           f"{what}: arms {tied.tolist()} are tied for the largest estimate and each should be "
           f"chosen about 1/{len(tied)} of the time, but in {n} calls you only ever chose "
           f"{chosen}. np.argmax always returns the first maximum; choose at random, with rng, "
           "among all the arms whose estimate equals the maximum")
    share = counts[tied] / n
    p = 1 / len(tied)
    tolerance = 4.5 * math.sqrt(p * (1 - p) / n)
    expect(np.all(np.abs(share - p) <= tolerance),
           f"{what}: the tied arms {tied.tolist()} should each be chosen about "
           f"{p:.2f} of the time; your shares over {n} calls were {np.round(share, 3).tolist()}")


@EXERCISE.check("01.epsilon_greedy", points=1)
def breaks_ties_at_random(epsilon_greedy):
    """ties for the largest estimate are broken uniformly at random"""
    _check_ties(epsilon_greedy, [1.0, 3.0, 3.0, 0.0, 3.0], seed=1)


def _check_exploration(epsilon_greedy, Q, epsilon, seed, n):
    """Shares of n choices within 4.5 standard errors; with epsilon = 1 every arm appears."""
    Q = np.asarray(Q, dtype=float)
    k = len(Q)
    greedy = int(np.argmax(Q))
    what = f"Q = {Q.tolist()}, epsilon = {epsilon}"
    counts = _choices(epsilon_greedy, Q, epsilon, n, seed, what)
    share = counts / n
    expected = np.full(k, epsilon / k)
    expected[greedy] += 1 - epsilon
    # 4.5 standard errors, plus 3 choices for the skewed tail of a rarely chosen arm
    tolerance = 4.5 * np.sqrt(expected * (1 - expected) / n) + 3 / n
    expect(np.all(np.abs(share - expected) <= tolerance),
           f"{what}: over {n} calls each arm should be chosen with probability "
           f"{np.round(expected, 3).tolist()} (a random arm, which may be the greedy one, with "
           f"probability epsilon; else the greedy arm), but your shares were "
           f"{np.round(share, 3).tolist()}. Hint: explore when a uniform draw from rng is "
           "below epsilon, and then choose among all the arms, the greedy one included")


@EXERCISE.check("01.epsilon_greedy", points=1)
def explores_with_probability_epsilon(epsilon_greedy):
    """with probability epsilon it picks an arm uniformly at random, the greedy one included"""
    _check_exploration(epsilon_greedy, [0.0, 5.0], 1.0, seed=2, n=40)
    _check_exploration(epsilon_greedy, [0.0, 0.0, 5.0, 0.0], 0.25, seed=3, n=120)


@EXERCISE.check("01.epsilon_greedy", points=1)
def uses_the_generator_it_is_given(epsilon_greedy):
    """all randomness comes from rng, so the same seed gives the same choices"""
    def arms(rng):
        Q = np.array([1.0, 1.0, 0.0, 1.0])
        return [_as_arm(epsilon_greedy(Q, 0.5, rng), 4, "Q = [1, 1, 0, 1], epsilon = 0.5")
                for _ in range(20)]

    _expect_seeded(arms, 5, "20 calls with epsilon = 0.5", "draw every random number from "
                   "rng (rng.random(), rng.integers, rng.choice), not from np.random or the "
                   "random module")


@EXERCISE.check("01.epsilon_greedy", points=2, hidden=True)
def other_arms_ties_and_epsilons(epsilon_greedy):
    """other numbers of arms, ties among negative values, epsilon = 1 and 0.3"""
    _check_ties(epsilon_greedy, [-2.0, -0.5, -1.0, -0.5, -3.0, -0.5, -0.5], seed=11, n=80)
    _check_exploration(epsilon_greedy, [0.3, -1.0, 0.1, 2.0, 0.0, 1.9], 0.3, seed=12, n=150)
    _check_exploration(epsilon_greedy, [0.0, 1.0, 2.0, 3.0, 4.0], 1.0, seed=13, n=80)


# --- update_estimate ----------------------------------------------------------------------------

def _update(update_estimate, Q, N, action, reward, what):
    Q_before, N_before = Q.copy(), N.copy()
    returned = update_estimate(Q, N, action, reward)
    if np.array_equal(Q, Q_before) and np.array_equal(N, N_before):
        hint = (" It returned new values instead: the function's return value is ignored."
                if returned is not None else "")
        expect(False, f"{what}: Q and N were not changed. Update them in place: write into "
               f"the arrays you were given (Q[action] = ..., N[action] = ...), do not build "
               f"new ones.{hint}")


@EXERCISE.check("01.update_estimate", points=1)
def first_reward_becomes_the_estimate(update_estimate):
    """after one reward of 2 for arm 1, Q[1] = 2 and N[1] = 1, other arms unchanged"""
    Q, N = np.zeros(3), np.zeros(3)
    _update(update_estimate, Q, N, 1, 2.0, "Q = [0, 0, 0], N = [0, 0, 0], arm 1, reward 2")
    expect_close(N, [0, 1, 0], "N after one reward for arm 1")
    expect_close(Q, [0, 2, 0], "Q after one reward of 2 for arm 1 (hint: with N[1] = 1 the "
                 "step size 1/N is 1, so the estimate becomes the reward)")


@EXERCISE.check("01.update_estimate", points=1)
def estimate_is_the_average_of_the_rewards(update_estimate):
    """rewards 4, 6, 2 for arm 0 give the estimates 4, 5, 4 (their running averages)"""
    Q, N = np.zeros(2), np.zeros(2)
    for reward, mean in zip([4.0, 6.0, 2.0], [4.0, 5.0, 4.0]):
        _update(update_estimate, Q, N, 0, reward, f"arm 0, reward {reward:g}")
        expect_close(Q, [mean, 0.0], f"Q after the rewards so far (their average is {mean:g}; "
                     "hint: the step size is 1 / N[a], with N[a] already counting this reward)")
    expect_close(N, [3, 0], "N after three rewards for arm 0")


@EXERCISE.check("01.update_estimate", points=2, hidden=True)
def many_arms_random_rewards_and_nonzero_start(update_estimate):
    """50 random rewards on 5 arms give the sample means; a starting Q1 = 5 is forgotten"""
    rng = np.random.default_rng(21)
    Q, N = np.zeros(5), np.zeros(5)
    seen = [[] for _ in range(5)]
    for _ in range(50):
        action, reward = int(rng.integers(5)), float(rng.normal(1.0, 2.0))
        _update(update_estimate, Q, N, action, reward, f"arm {action}, reward {reward:.3f}")
        seen[action].append(reward)
    expect_close(Q, [np.mean(s) if s else 0.0 for s in seen],
                 "Q after 50 random rewards should be each arm's average reward")
    expect_close(N, [len(s) for s in seen], "N after 50 random rewards")
    Q, N = np.full(3, 5.0), np.zeros(3)
    _update(update_estimate, Q, N, 2, -1.0, "Q = [5, 5, 5], N = [0, 0, 0], arm 2, reward -1")
    expect_close(Q, [5, 5, -1], "with sample averages the first reward replaces the initial "
                 "value 5 (step size 1/N = 1)")


# --- ucb_scores ---------------------------------------------------------------------------------

def _expected_ucb(Q, N, t, c):
    Q, N = np.asarray(Q, dtype=float), np.asarray(N, dtype=float)
    scores = np.full(len(Q), np.inf)
    tried = N > 0
    scores[tried] = Q[tried] + c * np.sqrt(math.log(t) / N[tried])
    return scores


def _check_ucb(ucb_scores, Q, N, t, c):
    Q, N = np.asarray(Q, dtype=float), np.asarray(N, dtype=float)
    what = f"Q = {np.round(Q, 3).tolist()}, N = {N.tolist()}, t = {t}, c = {c:g}"
    Q_before, N_before = Q.copy(), N.copy()
    with np.errstate(all="ignore"):
        scores = np.asarray(ucb_scores(Q, N, t, c), dtype=float)
    expect(np.array_equal(Q, Q_before) and np.array_equal(N, N_before),
           f"{what}: ucb_scores changed Q or N; only read them")
    expected = _expected_ucb(Q, N, t, c)
    expect(scores.shape == expected.shape,
           f"{what}: return one score per arm, shape {expected.shape}; got shape {scores.shape}")
    untried = N == 0
    expect(not np.isnan(scores).any(),
           f"{what}: your scores contain nan at arms {np.flatnonzero(np.isnan(scores)).tolist()}"
           + (" (at t = 1, ln t = 0 and 0 / 0 is nan: set the untried arms to np.inf "
              "explicitly)" if t == 1 else " (set untried arms, N = 0, to np.inf)"))
    expect(np.all(np.isposinf(scores[untried])),
           f"{what}: arms with N = 0 are untried and count as maximising: their score should "
           f"be +inf (np.inf), got {scores[untried].tolist()}")
    expect_close(scores[~untried], expected[~untried],
                 f"{what}: scores of the tried arms should be Q + c * sqrt(ln t / N) "
                 "(natural log, np.log)")


@EXERCISE.check("01.ucb_scores", points=1)
def scores_are_q_plus_the_bonus(ucb_scores):
    """Q + c sqrt(ln t / N) for arms that have been tried"""
    _check_ucb(ucb_scores, [0.5, 0.2, 0.9], [3, 1, 5], 10, 2.0)


@EXERCISE.check("01.ucb_scores", points=1)
def untried_arms_score_infinity(ucb_scores):
    """arms with N = 0 get +inf, so they are tried first"""
    _check_ucb(ucb_scores, [0.0, 1.2, 0.0, 0.4], [0, 2, 0, 1], 4, 2.0)


@EXERCISE.check("01.ucb_scores", points=1)
def first_step_scores_are_all_infinite(ucb_scores):
    """at t = 1 no arm has been tried: every score is +inf, not nan"""
    _check_ucb(ucb_scores, np.zeros(4), np.zeros(4), 1, 2.0)


@EXERCISE.check("01.ucb_scores", points=2, hidden=True)
def other_values_and_the_first_step(ucb_scores):
    """UCB1's c = sqrt 2 on other values, and t = 1 with every arm untried"""
    rng = np.random.default_rng(31)
    _check_ucb(ucb_scores, rng.normal(size=6), rng.integers(1, 20, size=6), 57, math.sqrt(2))
    _check_ucb(ucb_scores, np.zeros(5), np.zeros(5), 1, 2.0)
    _check_ucb(ucb_scores, [0.3, 0.0, 0.5], [2, 0, 1], 4, 1.0)
    _check_ucb(ucb_scores, [1.0, 2.0], [4, 4], 9, 0.0)


# --- thompson_step -------------------------------------------------------------------------------

def _step(thompson_step, alpha, beta, pull, rng, what):
    result = thompson_step(alpha, beta, pull, rng)
    expect(isinstance(result, tuple) and len(result) == 2,
           f"{what}: return the tuple (arm, reward); got {result!r}")
    arm = _as_arm(result[0], len(alpha), what)
    return arm, result[1]


def _thompson_shares(thompson_step, alpha, beta, n, seed, what):
    rng = np.random.default_rng(seed)
    counts = np.zeros(len(alpha), dtype=int)
    for _ in range(n):
        arm, _ = _step(thompson_step, np.array(alpha, dtype=float), np.array(beta, dtype=float),
                       Fixture("pull", reward=1), rng, what)
        counts[arm] += 1
    return counts / n


def _integral(y, x):
    """The trapezoidal rule (numpy's trapz / trapezoid, whose name changed in numpy 2.0)."""
    return float(np.sum((y[1:] + y[:-1]) / 2 * np.diff(x)))


def _p_first_beats_second(a0, b0, a1, b1):
    """P(theta_0 > theta_1) for independent Beta draws, by numerical integration."""
    x = np.linspace(0.0, 1.0, 20001)
    density0 = x ** (a0 - 1) * (1 - x) ** (b0 - 1)
    density0 /= _integral(density0, x)
    density1 = x ** (a1 - 1) * (1 - x) ** (b1 - 1)
    density1 /= _integral(density1, x)
    cdf1 = np.concatenate([[0.0], np.cumsum((density1[1:] + density1[:-1]) / 2 * np.diff(x))])
    return _integral(density0 * cdf1, x)


@EXERCISE.check("01.thompson_step", points=1)
def chooses_the_arm_the_posterior_is_sure_of(thompson_step):
    """with Beta(50, 1) for arm 1 and Beta(1, 50) elsewhere it picks arm 1"""
    share = _thompson_shares(thompson_step, [1, 50, 1], [50, 1, 50], 20, 41,
                             "alpha = [1, 50, 1], beta = [50, 1, 50]")
    expect(share[1] == 1.0, f"alpha = [1, 50, 1], beta = [50, 1, 50]: arm 1's success "
           f"probability is almost surely near 1 and the others' near 0, but you chose arm 1 "
           f"only {share[1]:.0%} of the time; hint: draw one success probability per arm "
           "from its Beta(alpha, beta) with rng, and choose the arm with the largest draw")


@EXERCISE.check("01.thompson_step", points=1)
def counts_the_reward_of_the_chosen_arm(thompson_step):
    """a reward of 1 adds 1 to the chosen arm's alpha, a reward of 0 adds 1 to its beta"""
    for reward in (1, 0):
        alpha, beta = np.ones(4), np.ones(4)
        pull = Fixture("pull", reward=reward)
        what = f"alpha = beta = [1, 1, 1, 1], the pull pays {reward}"
        arm, returned = _step(thompson_step, alpha, beta, pull, np.random.default_rng(42), what)
        pulled = pull.state.get("log", [])
        expect(pulled == [arm], f"{what}: call pull(arm) exactly once with the arm you return; "
               f"you returned arm {arm} and pulled {pulled}")
        expect(returned == reward, f"{what}: return the reward pull gave ({reward}), "
               f"got {_show(returned)}")
        expected_alpha, expected_beta = np.ones(4), np.ones(4)
        (expected_alpha if reward else expected_beta)[arm] += 1
        expect_close(alpha, expected_alpha, f"{what}: alpha after the step (in place: a "
                     "success adds 1 to the chosen arm's alpha)")
        expect_close(beta, expected_beta, f"{what}: beta after the step (in place: a "
                     "failure adds 1 to the chosen arm's beta)")


@EXERCISE.check("01.thompson_step", points=1)
def samples_instead_of_taking_the_mean(thompson_step):
    """with Beta(3, 2) against Beta(2, 3) it picks arm 0 only as often as its draw wins"""
    expected = _p_first_beats_second(3, 2, 2, 3)
    n = 150
    share = _thompson_shares(thompson_step, [3, 2], [2, 3], n, 43,
                             "alpha = [3, 2], beta = [2, 3]")
    expect(abs(share[0] - expected) <= 4.5 * math.sqrt(expected * (1 - expected) / n),
           f"alpha = [3, 2], beta = [2, 3]: arm 0 should win the draw with probability "
           f"{expected:.3f}, but you chose it {share[0]:.3f} of the time"
           + ("; always choosing the arm with the larger mean alpha / (alpha + beta) is greedy, "
              "not Thompson sampling: draw theta = rng.beta(alpha, beta) and take its argmax"
              if share[0] > 0.95 else ""))


@EXERCISE.check("01.thompson_step", points=1)
def thompson_uses_the_generator_it_is_given(thompson_step):
    """the draws come from rng, so the same seed gives the same arms"""
    def arms(rng):
        return [_step(thompson_step, np.array([2.0, 2.0, 2.0]), np.array([2.0, 2.0, 2.0]),
                      Fixture("pull", reward=1), rng, "alpha = beta = [2, 2, 2]")[0]
                for _ in range(15)]

    _expect_seeded(arms, 44, "15 steps", "draw theta with rng.beta(alpha, beta), not "
                   "np.random.beta")


@EXERCISE.check("01.thompson_step", points=2, hidden=True)
def uniform_priors_and_learning_a_bandit(thompson_step):
    """uniform priors choose every arm equally often; 120 steps find a bandit's best arm"""
    n = 100
    share = _thompson_shares(thompson_step, np.ones(5), np.ones(5), n, 51,
                             "alpha = beta = [1, 1, 1, 1, 1]")
    expect(np.all(share > 0) and np.all(np.abs(share - 0.2) <= 4.5 * math.sqrt(0.16 / n)),
           f"with uniform Beta(1, 1) priors every one of 5 arms should be chosen about 0.2 of "
           f"the time; your shares over {n} steps were {np.round(share, 3).tolist()}")
    probs = np.array([0.05, 0.2, 0.9, 0.3])
    pull, rng = Fixture("pull", probs=probs.tolist(), seed=52), np.random.default_rng(53)
    alpha, beta = np.ones(4), np.ones(4)
    steps = 120
    for _ in range(steps):
        _step(thompson_step, alpha, beta, pull, rng, "Bernoulli arms p = [0.05, 0.2, 0.9, 0.3]")
    pulls = alpha + beta - 2
    expect(pulls.sum() == steps, f"after {steps} steps alpha + beta should have grown by "
           f"{steps} in total, but grew by {pulls.sum():g}")
    expect(np.argmax(pulls) == 2 and pulls[2] > 60,
           f"on Bernoulli arms p = {probs.tolist()} Thompson sampling should pull the best arm "
           f"(2) most; your pulls per arm were {pulls.astype(int).tolist()}")


# --- run_testbed: the experiment ----------------------------------------------------------------

AGENTS = ("epsilon-greedy", "ucb")
REPLICAS = 20  # library runs per bandit, for the reference mean and its spread
LAST = 100     # the optimal-arm fraction is averaged over the last LAST steps


def _q_star(seed, runs, k=10):
    """The true values of `runs` bandits: q*(a) ~ N(0, 1) (S&B section 2.3)."""
    return np.random.default_rng(seed).normal(size=(runs, k))


@functools.lru_cache(maxsize=16)
def _reference(q_seed, runs, k, agent, param, steps):
    """Mean and standard error of the two statistics, from the library on the same bandits.

    Each bandit is played REPLICAS times by `rlcourse.bandits.simulate`; the statistics
    (average reward over all steps, fraction of optimal arms over the last LAST steps) are
    averaged over bandits, and their standard error for an average over `runs` bandits is
    the within-bandit spread: the bandits themselves are the same for the student.
    """
    q_star = _q_star(q_seed, runs, k)
    testbed = bandits.GaussianTestbed(k=k, runs=runs * REPLICAS, seed=0)
    testbed.q_star = np.repeat(q_star, REPLICAS, axis=0)
    learner = bandits.EpsilonGreedy(param) if agent == "epsilon-greedy" else bandits.UCB(param)
    result = bandits.simulate(learner, testbed, steps, seed=q_seed + 1000)
    stats = [result.rewards.mean(axis=1), result.optimal[:, -LAST:].mean(axis=1)]
    out = []
    for values in stats:
        per_bandit = values.reshape(runs, REPLICAS)
        spread = per_bandit.var(axis=1, ddof=1).mean()
        se = math.sqrt(spread / runs * (1 + 1 / REPLICAS))
        out.append((float(per_bandit.mean()), se))
    return tuple(out)


def _testbed(run_testbed, q_star, agent, param, steps, seed, what):
    given = q_star.copy()
    result = run_testbed(given, agent, param, steps, seed)
    expect(np.array_equal(given, q_star), f"{what}: run_testbed changed q_star; only read it")
    expect(isinstance(result, tuple) and len(result) == 2,
           f"{what}: return the pair (average_reward, optimal_fraction); got "
           f"{type(result).__name__}")
    rewards, optimal = (np.asarray(x, dtype=float) for x in result)
    runs = len(q_star)
    for name, values in (("average_reward", rewards), ("optimal_fraction", optimal)):
        expect(values.shape == (steps,), f"{what}: {name} should hold one number per step, "
               f"shape ({steps},), averaged over the {runs} runs; got shape "
               f"{tuple(values.shape)} (hint: average over the runs, axis 0 of a (runs, "
               "steps) array)")
        expect(np.all(np.isfinite(values)), f"{what}: {name} contains nan or inf")
    counts = optimal * runs
    expect(np.all((optimal >= 0) & (optimal <= 1)) and np.allclose(counts, np.round(counts)),
           f"{what}: optimal_fraction[t] is the fraction of the {runs} runs whose arm at step "
           f"t was an optimal arm of that run's bandit (argmax of q_star[run]), so a "
           f"multiple of 1/{runs} between 0 and 1; got values such as "
           f"{_show(float(optimal[np.argmax(np.abs(counts - np.round(counts)))]))}")
    return rewards, optimal


def _check_against_library(run_testbed, q_seed, runs, agent, param, steps, seed, what):
    q_star = _q_star(q_seed, runs)
    rewards, optimal = _testbed(run_testbed, q_star, agent, param, steps, seed, what)
    (mean_reward, se_reward), (mean_optimal, se_optimal) = _reference(
        q_seed, runs, q_star.shape[1], agent, param, steps)
    got_reward, got_optimal = float(rewards.mean()), float(optimal[-LAST:].mean())
    hint = ("hint: in every run start from Q = N = 0, choose with your own functions, draw "
            "the reward from N(q_star[run, arm], 1), update, and count the step as optimal "
            "when arm == argmax(q_star[run])")
    expect(abs(got_reward - mean_reward) <= 4.5 * se_reward,
           f"{what}: the reward averaged over all {steps} steps and {runs} runs should be "
           f"{mean_reward:.3f} give or take {4.5 * se_reward:.3f} (4.5 standard errors), but "
           f"yours is {got_reward:.3f}; {hint}")
    expect(abs(got_optimal - mean_optimal) <= 4.5 * se_optimal,
           f"{what}: over the last {LAST} steps an optimal arm should be chosen "
           f"{mean_optimal:.1%} of the time give or take {4.5 * se_optimal:.1%}, but yours is "
           f"{got_optimal:.1%}; {hint}")
    return got_reward, got_optimal


@EXERCISE.check("01.run_testbed", points=1)
def testbed_returns_curves_and_uses_the_seed(run_testbed):
    """two curves of one number per step; the same seed gives the same run"""
    q_star = _q_star(60, 5)
    what = "5 bandits, 30 steps, epsilon-greedy with epsilon = 0.1"
    first = _testbed(run_testbed, q_star, "epsilon-greedy", 0.1, 30, 7, what)
    again = _testbed(run_testbed, q_star, "epsilon-greedy", 0.1, 30, 7, what)
    other = _testbed(run_testbed, q_star, "epsilon-greedy", 0.1, 30, 8, what)
    expect(all(np.array_equal(a, b) for a, b in zip(first, again)),
           f"{what}: two calls with seed 7 gave different results: create "
           "rng = np.random.default_rng(seed) once and draw every random number from it "
           "(your agents' choices and the rewards), never from np.random")
    expect(not np.array_equal(first[0], other[0]),
           f"{what}: seeds 7 and 8 gave the same average rewards: use the seed you are given")


@EXERCISE.check("01.run_testbed", points=1)
def greedy_agent_matches_figure_2_2(run_testbed):
    """the greedy agent (epsilon = 0) on 100 bandits for 500 steps"""
    _check_against_library(run_testbed, 61, 100, "epsilon-greedy", 0.0, 500, 1,
                           "greedy (epsilon = 0), 100 bandits, 500 steps")


@EXERCISE.check("01.run_testbed", points=1)
def epsilon_greedy_matches_figure_2_2(run_testbed):
    """epsilon = 0.1 on the same bandits: more reward and far more optimal arms than greedy"""
    _check_against_library(run_testbed, 61, 100, "epsilon-greedy", 0.1, 500, 2,
                           "epsilon = 0.1, 100 bandits, 500 steps")


@EXERCISE.check("01.run_testbed", points=1)
def ucb_matches_figure_2_4(run_testbed):
    """UCB with c = 2 on the same bandits (S&B Figure 2.4)"""
    _check_against_library(run_testbed, 61, 100, "ucb", 2.0, 500, 3,
                           "UCB with c = 2, 100 bandits, 500 steps")


@EXERCISE.check("01.run_testbed", points=2, hidden=True)
def other_bandits_and_settings(run_testbed):
    """other bandits and seeds; epsilon = 0.01 and UCB with c = 1"""
    _check_against_library(run_testbed, 62, 100, "epsilon-greedy", 0.01, 400, 4,
                           "epsilon = 0.01, 100 bandits, 400 steps")
    _check_against_library(run_testbed, 63, 100, "ucb", 1.0, 400, 5,
                           "UCB with c = 1, 100 bandits, 400 steps")
