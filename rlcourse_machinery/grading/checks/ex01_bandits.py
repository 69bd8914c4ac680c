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
from rlcourse_machinery.grading.core import Exercise, expect, expect_close, number, numbers
from rlcourse_machinery.grading.fixtures import Fixture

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
           f"{what}: return the arm as a whole number (int), got {number(value)} "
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
    """with epsilon = 0 it always picks the arm with the largest estimate, even by a hair"""
    for Q in ([0.2, 1.5, -0.3, 0.9], [1e-7, 0.0, 0.0, 2e-7]):
        greedy = int(np.argmax(Q))
        what = f"Q = {numbers(Q)}, epsilon = 0"
        counts = _choices(epsilon_greedy, Q, 0.0, 30, 0, what)
        if counts[greedy] == 30:
            continue
        chosen = np.flatnonzero(counts).tolist()
        if Q[greedy] - np.partition(Q, -2)[-2] < 1e-6:
            hint = (f"arm {greedy}'s estimate is the largest, if only by "
                    f"{number(Q[greedy] - np.partition(Q, -2)[-2])}: only exactly equal "
                    "estimates are tied (Q == Q.max()); noise added to Q reorders near-equal arms")
        elif len(chosen) == 1 and chosen[0] == int(np.argmin(Q)):
            hint = "that is the arm with the smallest estimate: greedy means the largest"
        elif len(chosen) > 1:
            hint = ("with epsilon = 0 there is no exploration: explore only when rng.random() "
                    "< epsilon")
        else:
            hint = "the greedy arm is the argmax of Q"
        expect(False, f"{what}: the greedy arm is {greedy}, but in 30 calls you chose arms "
               f"{chosen} (counts {counts.tolist()}); {hint}")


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
    hint = ("np.argmax always returns the first maximum; " if chosen == [int(tied[0])]
            else "")
    expect(len(chosen) == len(tied),
           f"{what}: arms {tied.tolist()} are tied for the largest estimate and each should be "
           f"chosen about 1/{len(tied)} of the time, but in {n} calls you only chose "
           f"{chosen}. {hint}choose at random (with rng) among all arms equal to the maximum")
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
    never = np.flatnonzero(counts == 0).tolist()
    if epsilon == 1 and never:  # a fair choice misses an arm with probability below 1e-7
        hint = ("the random arm may be the greedy one" if never == [greedy] else
                "rng.integers(k) gives 0 .. k-1" if never in ([0], [k - 1]) else
                "choose among all k arms")
        expect(False, f"{what}: with epsilon = 1 every choice is a uniformly random arm, but "
               f"in {n} calls you never chose arm(s) {never} (counts {counts.tolist()}); {hint}")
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
    with np.errstate(all="ignore"):
        returned = update_estimate(Q, N, action, reward)
    bad = np.flatnonzero(~np.isfinite(Q))
    if bad.size:
        hint = (f"N[{action}] was {number(float(N_before[action]))} before this pull: count the "
                "pull first, then divide by the new N" if N_before[action] == 0 else
                "the step size is 1 / N[action]")
        expect(False, f"{what}: Q[{int(bad[0])}] became {number(float(Q[bad[0]]))}; {hint}")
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


def _update_hint(Q_old, N_old, Q, N, action, reward):
    """What the student's update did differently, from the arrays before and after."""
    others = [a for a in range(len(Q)) if a != action
              and (Q[a] != Q_old[a] or N[a] != N_old[a])]
    if others:
        return f"you also changed arm(s) {others}: only Q[{action}] and N[{action}] change"
    n = N_old[action] + 1
    if N[action] != n:
        return (f"N[{action}] should count this pull: {number(n)}, not {number(float(N[action]))}")
    if reward == Q_old[action]:
        return "the step size is 1 / N[action]"
    step = (Q[action] - Q_old[action]) / (reward - Q_old[action])
    if np.isfinite(step) and step > 0 and abs(1 / step - round(1 / step)) < 1e-6:
        return (f"your estimate moved 1/{round(1 / step)} of the way to the reward, but arm "
                f"{action} has now been paid {number(n)} time(s): the step size is "
                f"1 / N[{action}], that arm's own count after this pull")
    return (f"Q[{action}] should move 1/{number(n)} of the way from {number(float(Q_old[action]))} "
            f"to the reward (the step size 1 / N[{action}])")


def _check_sequence(update_estimate, k, pulls, what):
    """Run the pulls [(arm, reward), ...] from Q = N = 0; compare after every pull."""
    Q, N = np.zeros(k), np.zeros(k)
    Q_ref, N_ref = np.zeros(k), np.zeros(k)
    done = []
    for action, reward in pulls:
        Q_old, N_old = Q.copy(), N.copy()
        done.append(f"(arm {action}, {number(reward)})")
        _update(update_estimate, Q, N, action, reward, f"{what}, arm {action}, reward "
                f"{number(reward)}")
        N_ref[action] += 1
        Q_ref[action] += (reward - Q_ref[action]) / N_ref[action]
        if np.allclose(Q, Q_ref) and np.allclose(N, N_ref):
            continue
        shown = ", ".join(done[-4:])
        expect(False, f"{what}: after the pulls {'..., ' if len(done) > 4 else ''}{shown} "
               f"Q should be {numbers(Q_ref)} and N {numbers(N_ref)}, but yours are "
               f"{numbers(Q)} and {numbers(N)}; "
               + _update_hint(Q_old, N_old, Q, N, action, reward))


@EXERCISE.check("01.update_estimate", points=1)
def estimate_is_the_average_of_the_rewards(update_estimate):
    """rewards 4, 6, 2 for arm 0 give 4, 5, 4; pulls of three arms mixed keep each arm's mean"""
    Q, N = np.zeros(2), np.zeros(2)
    for reward, mean in zip([4.0, 6.0, 2.0], [4.0, 5.0, 4.0]):
        _update(update_estimate, Q, N, 0, reward, f"arm 0, reward {reward:g}")
        expect_close(Q, [mean, 0.0], f"Q after the rewards so far (their average is {mean:g}; "
                     "hint: the step size is 1 / N[a], with N[a] already counting this reward)")
    expect_close(N, [3, 0], "N after three rewards for arm 0")
    rng = np.random.default_rng(22)  # a fixed mix of arms, the same on every run
    pulls = [(int(a), float(r)) for a, r in zip(rng.integers(3, size=12),
                                                   rng.normal(1.0, 2.0, size=12).round(1))]
    _check_sequence(update_estimate, 3, pulls, "3 arms from Q = N = 0")


@EXERCISE.check("01.update_estimate", points=2, hidden=True)
def many_arms_random_rewards_and_nonzero_start(update_estimate):
    """random rewards on 1, 5 and 6 arms give the sample means; a starting Q1 = 5 is forgotten"""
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
    rng = np.random.default_rng(23)
    _check_sequence(update_estimate, 1, [(0, float(r)) for r in rng.normal(size=6).round(2)],
                    "hidden: one arm, 6 rewards (the running average)")
    pulls = [(int(a), float(r)) for a, r in zip(rng.integers(6, size=30),
                                                   rng.normal(size=30).round(2))]
    _check_sequence(update_estimate, 6, pulls, "hidden: 6 arms, 30 mixed pulls (each arm's "
                    "own count)")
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
    what = f"Q = {numbers(np.round(Q, 3))}, N = {numbers(N)}, t = {t}, c = {c:g}"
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
           f"be +inf (np.inf), got {numbers(scores[untried])} (set them after computing the "
           "others; do not replace N = 0 by another count)")
    tried = ~untried
    if np.allclose(scores[tried], expected[tried], rtol=1e-6, atol=1e-8):
        return
    q, n = Q[tried], N[tried]
    alternatives = [  # what a tried arm's score looks like under other readings of eq. 2.10
        (q + c * np.sqrt(np.log10(t) / n), "your bonus uses log10: use the natural log, np.log"),
        (q + c * np.log(t) / n, "your bonus has no square root"),
        (q + c * np.sqrt(np.log(t + 1) / n), "your bonus uses ln(t + 1): t is the step itself"),
        (q + np.sqrt(c * np.log(t) / n), "c multiplies the square root, it is not inside it"),
        (q + c * np.sqrt(np.log(t) / (n + 1)), "divide by N itself, not N + 1"),
        (q - c * np.sqrt(np.log(t) / n), "the bonus is added to Q, not subtracted")]
    hint = next((text for values, text in alternatives
                 if values.shape == scores[tried].shape and np.allclose(values, scores[tried])),
                "the score of a tried arm is Q + c * sqrt(ln t / N)")
    expect(False, f"{what}: the tried arms' scores should be {numbers(expected[tried])}, got "
           f"{numbers(scores[tried])}; {hint}")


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
    """UCB1's c = sqrt 2 on other values, t = 1 with every arm untried, one arm, a large t"""
    rng = np.random.default_rng(31)
    _check_ucb(ucb_scores, rng.normal(size=6), rng.integers(1, 20, size=6), 57, math.sqrt(2))
    _check_ucb(ucb_scores, np.zeros(5), np.zeros(5), 1, 2.0)
    _check_ucb(ucb_scores, [0.3, 0.0, 0.5], [2, 0, 1], 4, 1.0)
    _check_ucb(ucb_scores, [1.0, 2.0], [4, 4], 9, 0.0)
    _check_ucb(ucb_scores, [0.7], [3], 5, 2.0)           # one arm
    _check_ucb(ucb_scores, rng.normal(size=4), rng.integers(100, 5000, size=4), 12000, 0.5)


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
        if pulled and returned == pulled[-1] and arm == reward and arm != returned:
            expect(False, f"{what}: you returned ({arm}, {number(returned)}) and pulled arm "
                   f"{pulled[-1]}: return (arm, reward), in that order")
        expect(pulled == [arm], f"{what}: call pull(arm) exactly once with the arm you return; "
               f"you returned arm {arm} and pulled {pulled}")
        expect(returned == reward, f"{what}: return the reward pull gave ({reward}), "
               f"got {number(returned)}")
        expected_alpha, expected_beta = np.ones(4), np.ones(4)
        (expected_alpha if reward else expected_beta)[arm] += 1
        expect_close(alpha, expected_alpha, f"{what}: alpha after the step (in place: a "
                     "success adds 1 to the chosen arm's alpha)")
        expect_close(beta, expected_beta, f"{what}: beta after the step (in place: a "
                     "failure adds 1 to the chosen arm's beta)")


def _check_draws(thompson_step, seed, count, what):
    """Each step from a fresh generator: the arm must be the argmax of rng.beta(alpha, beta)."""
    gen = np.random.default_rng(seed)
    rules = {  # other rules a wrong step may follow, each with its hint
        "mean": ("that is the arm with the largest mean alpha / (alpha + beta), which is greedy: "
                 "take the largest draw"),
        "prior": ("your arms fit Beta(alpha + 1, beta + 1): alpha and beta already hold the "
                  "Beta(1, 1) prior"),
        "swapped": "your arms fit Beta(beta, alpha): the first parameter counts successes",
        "argmin": "your arms are those of the smallest draw: take the largest"}
    fits, first = dict.fromkeys(rules, True), None
    for i in range(count):
        k = 2 + i % 4
        alpha = gen.integers(1, 9, size=k).astype(float)
        beta = gen.integers(1, 9, size=k).astype(float)
        step_seed = seed * 100 + i
        arm, _ = _step(thompson_step, alpha.copy(), beta.copy(), Fixture("pull", reward=1),
                       np.random.default_rng(step_seed), what)
        theta = np.random.default_rng(step_seed).beta(alpha, beta)
        other = {"mean": np.argmax(alpha / (alpha + beta)),
                 "prior": np.argmax(np.random.default_rng(step_seed).beta(alpha + 1, beta + 1)),
                 "swapped": np.argmax(np.random.default_rng(step_seed).beta(beta, alpha)),
                 "argmin": np.argmin(theta)}
        for rule in rules:
            fits[rule] &= bool(other[rule] == arm)
        if first is None and arm != int(np.argmax(theta)):
            first = (alpha, beta, step_seed, theta, arm)
    if first is None:
        return
    alpha, beta, step_seed, theta, arm = first
    hint = next((rules[rule] for rule in rules if fits[rule]),
                "draw theta = rng.beta(alpha, beta) first (one per arm, in arm order), "
                "then np.argmax(theta)")
    expect(False, f"{what}: alpha = {numbers(alpha)}, beta = {numbers(beta)}, rng = "
           f"default_rng({step_seed}): rng.beta(alpha, beta) draws "
           f"{numbers(np.round(theta, 3))}, so arm {int(np.argmax(theta))}, but you chose "
           f"{arm}; {hint}")


@EXERCISE.check("01.thompson_step", points=1)
def samples_instead_of_taking_the_mean(thompson_step):
    """the arm is the argmax of the draws rng.beta(alpha, beta), not of the means"""
    _check_draws(thompson_step, 43, 24, "24 steps on random alpha, beta")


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
    """uniform priors choose every arm alike; 120 steps find the best arm; other draws"""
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
    _check_draws(thompson_step, 54, 20, "hidden: the largest draw, other alpha, beta")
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
           f"{number(float(optimal[np.argmax(np.abs(counts - np.round(counts)))]))}")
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


def _ucb_allowed(Q, N, t, c):
    """The arms UCB may pull at step t (all maxima; untried arms first)."""
    if np.any(N == 0):
        return np.flatnonzero(N == 0)
    scores = Q + c * np.sqrt(math.log(t) / N)
    return np.flatnonzero(scores >= scores.max() - 1e-9 * (1 + abs(scores.max())))


def _replay(run_testbed, agent, param, seed, count, steps, what):
    """One 2-armed bandit per call, runs = 1: its curves give the arm (optimal or not) and
    the reward of every step, so every choice can be checked against your Q, N and t."""
    gen = np.random.default_rng(seed)
    for i in range(count):
        q_row = gen.normal(size=2).round(2)
        while q_row[0] == q_row[1]:
            q_row = gen.normal(size=2).round(2)
        run_seed = seed * 100 + i
        call = (f"{what}: q_star = [{number(q_row[0])}, {number(q_row[1])}] (one bandit, "
                f"runs = 1), {steps} steps, seed {run_seed}")
        rewards, optimal = _testbed(run_testbed, q_row[None, :].copy(), agent, param, steps,
                                    run_seed, call)
        best = int(np.argmax(q_row))
        arms = np.where(optimal > 0.5, best, 1 - best)
        Q, N = np.zeros(2), np.zeros(2)
        for t in range(1, steps + 1):
            arm, reward = int(arms[t - 1]), float(rewards[t - 1])
            expect(reward != 0.0, f"{call}: at step {t} your average reward is exactly 0, "
                   "which a draw from N(q*, 1) never is: was this step played? (t = 1 .. "
                   "steps, every one recorded)")
            expect(reward != q_row[arm], f"{call}: at step {t} your reward is exactly "
                   f"q_star[0, {arm}] = {number(q_row[arm])}: record (and learn from) the reward "
                   "drawn from N(q_star[run, arm], 1), not its mean")
            state = f"at step t = {t}, N = {numbers(N)}, Q = {numbers(np.round(Q, 4))}"
            if agent == "ucb":
                allowed = _ucb_allowed(Q, N, t, param)
                if arm not in allowed:
                    scores = Q + param * np.sqrt(math.log(t) / N)
                    hint = "choose the arm with the largest ucb_scores(Q, N, t, c)"
                    if t > 1 and arm in _ucb_allowed(Q, N, t - 1, param):
                        hint = ("your choice fits ln(t - 1): t is the current step, 1 at the "
                                "first step")
                    elif arm in _ucb_allowed(Q, N, t + 1, param):
                        hint = "your choice fits ln(t + 1): t is 1 at the first step"
                    expect(False, f"{call}: {state}, the scores Q + c sqrt(ln t / N) are "
                           f"{numbers(np.round(scores, 4))}, so arm {int(allowed[0])}, but "
                           f"you pulled arm {arm}; {hint}")
            else:
                allowed = np.flatnonzero(Q >= Q.max() - 1e-12)
                expect(arm in allowed, f"{call}: {state} (the averages of the rewards you "
                       f"recorded), so greedy pulls arm {int(allowed[0])}, but you pulled arm "
                       f"{arm}; hint: with epsilon = 0 choose epsilon_greedy(Q, 0, rng) with "
                       "the Q your update_estimate keeps for this run")
            N[arm] += 1
            Q[arm] += (reward - Q[arm]) / N[arm]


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
    """the greedy agent (epsilon = 0) on 100 bandits for 500 steps; each choice greedy"""
    _check_against_library(run_testbed, 61, 100, "epsilon-greedy", 0.0, 500, 1,
                           "greedy (epsilon = 0), 100 bandits, 500 steps")
    _replay(run_testbed, "epsilon-greedy", 0.0, 64, 6, 30, "greedy, step by step")


@EXERCISE.check("01.run_testbed", points=1)
def epsilon_greedy_matches_figure_2_2(run_testbed):
    """epsilon = 0.1 on the same bandits: more reward and far more optimal arms than greedy"""
    _check_against_library(run_testbed, 61, 100, "epsilon-greedy", 0.1, 500, 2,
                           "epsilon = 0.1, 100 bandits, 500 steps")


@EXERCISE.check("01.run_testbed", points=1)
def ucb_matches_figure_2_4(run_testbed):
    """UCB with c = 2 on the same bandits (S&B Figure 2.4); each choice the largest score at t"""
    _check_against_library(run_testbed, 61, 100, "ucb", 2.0, 500, 3,
                           "UCB with c = 2, 100 bandits, 500 steps")
    _replay(run_testbed, "ucb", 2.0, 65, 16, 40, "UCB with c = 2, step by step")


@EXERCISE.check("01.run_testbed", points=2, hidden=True)
def other_bandits_and_settings(run_testbed):
    """other bandits and seeds; epsilon = 0.01, UCB with c = 1, and UCB with c = 3 step by step"""
    _check_against_library(run_testbed, 62, 100, "epsilon-greedy", 0.01, 400, 4,
                           "epsilon = 0.01, 100 bandits, 400 steps")
    _check_against_library(run_testbed, 63, 100, "ucb", 1.0, 400, 5,
                           "UCB with c = 1, 100 bandits, 400 steps")
    _replay(run_testbed, "ucb", 3.0, 66, 12, 40, "hidden: UCB with c = 3 on 2-armed bandits, "
            "each step's choice against Q, N and t = 1, 2, ...")
