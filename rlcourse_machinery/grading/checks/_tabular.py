"""What the checks of exercises 04, 05 and 06 share.

* plain-number messages (`number`, `numbers`) and array comparisons that show the first
  mismatching entries (`expect_table`), never a whole long array, never ``np.float64(..)``
  or ``-0.0``;
* one home for the random cases of the hidden checks (`random_steps`): tables and steps,
  terminal or not, with several step sizes and discounts;
* the two halves of a one-step update check, scored separately: the table after the update
  (`check_table`) and the returned TD error (`check_td_error`, `check_td_errors`), so that a
  right update that forgets ``return`` keeps the update's points; a step into a terminal
  state (`check_terminal_step`) and the hidden random steps (`check_random_steps`);
* `run_loop`: call a student's episode loop and insist on the documented result.

Nothing here is handed to the student's process: every argument a check passes is a plain
number, list, numpy array or an environment made with ``gym.make``.
"""

import numpy as np

from rlcourse_machinery.grading.core import expect, number, numbers  # noqa: F401  (shared)

SHOW = 4  # mismatching entries quoted in a message


def as_array(got, what, shape=None):
    """`got` as a float array, or a failure saying what came back instead."""
    expect(got is not None, f"{what}: your function returned None; return the array")
    try:
        array = np.asarray(got, dtype=float)
    except (TypeError, ValueError):
        expect(False, f"{what}: expected an array of numbers, got {type(got).__name__}")
    if shape is not None:
        expect(array.shape == tuple(shape), f"{what}: expected shape {tuple(shape)}, got "
               f"shape {array.shape}")
    return array


def expect_table(got, expected, what, hint="", atol=1e-8, rtol=1e-6):
    """Fail unless the arrays agree; the message quotes the first mismatching entries."""
    expected = np.asarray(expected, dtype=float)
    got = as_array(got, what, expected.shape)
    close = np.isclose(got, expected, atol=atol, rtol=rtol)
    if close.all():
        return
    wrong = np.argwhere(~close)
    quoted = []
    for index in wrong[:SHOW]:
        where = ", ".join(str(int(i)) for i in index)
        quoted.append(f"[{where}] is {number(got[tuple(index)])}, expected "
                      f"{number(expected[tuple(index)])}")
    more = f" (and {len(wrong) - SHOW} more)" if len(wrong) > SHOW else ""
    expect(False, f"{what}: {len(wrong)} of {got.size} entries differ; "
           + "; ".join(quoted) + more + (f". {hint}" if hint else ""))


def check_table(student_update, reference_update, table, args, what, hint=""):
    """Apply both updates to copies of `table`; compare the tables only."""
    expected = np.array(table, dtype=float)
    reference_update(expected, *args)
    got = np.array(table, dtype=float)
    student_update(got, *args)
    expect_table(got, expected, f"{what}: the table after your update", hint)


def check_td_error(student_update, reference_update, table, args, what):
    """The value the update returns must be the TD error (target minus the old value)."""
    delta = reference_update(np.array(table, dtype=float), *args)
    returned = student_update(np.array(table, dtype=float), *args)
    expect(returned is not None, f"{what}: your update returned None; return the TD error "
           "(the bracket: target minus the old value), here " + number(delta))
    try:
        value = float(np.asarray(returned, dtype=float))
    except (TypeError, ValueError):
        expect(False, f"{what}: return the TD error as one number, got "
               f"{type(returned).__name__}")
    if np.isclose(value, -delta) and not np.isclose(delta, 0):
        expect(False, f"{what}: you returned {number(value)}, the TD error with the wrong "
               "sign: it is target minus the old value, not the other way round")
    expect(np.isclose(value, delta), f"{what}: you returned {number(value)}; the TD error "
           f"target - old value is {number(delta)} (return it before or after the update, "
           "but computed from the value before it)")


def check_td_errors(student_update, reference_update, cases):
    """`check_td_error` on each ``(table, args, what)`` of `cases`."""
    for table, args, what in cases:
        check_td_error(student_update, reference_update, table, args, what)


def check_terminal_step(student_update, reference_update, table, args):
    """The table after a step into a terminal state whose row of Q holds 9s (the fixture of
    exercises 05 and 06): the target is the reward alone."""
    check_table(student_update, reference_update, table, args, "a step into a terminal state",
                "Hint: when terminated is True the target is just the reward; Q[3] holds 9s "
                "that must not be used")


def check_random_steps(student_update, reference_update, steps):
    """Both halves, table and TD error, on each ``(table, args)`` of `steps`
    (`random_steps`), named "random step k"."""
    for k, (table, args) in enumerate(steps):
        check_table(student_update, reference_update, table, args, f"random step {k + 1}")
        check_td_error(student_update, reference_update, table, args, f"random step {k + 1}")


def random_steps(seed, count, n_states, n_actions=None, with_next_action=False):
    """`count` random cases ``(table, args)`` for a hidden check.

    Tables are V of shape (n_states,) when `n_actions` is None, else Q (n_states,
    n_actions). ``args`` follow the updates' signatures: ``(state, reward, next_state,
    terminated, alpha, gamma)`` for V, ``(state, action, reward, next_state, terminated,
    alpha, gamma)`` for Q, with ``next_action`` after ``next_state`` when
    `with_next_action` (None when terminated). Terminal and non-terminal steps alternate;
    step sizes and discounts cycle through several values; one case steps to itself.
    """
    rng = np.random.default_rng(seed)
    alphas, gammas = [0.1, 0.5, 1.0, 0.3], [0.99, 0.9, 0.5, 1.0]
    cases = []
    for k in range(count):
        shape = (n_states,) if n_actions is None else (n_states, n_actions)
        table = np.round(rng.normal(size=shape), 3)
        state, next_state = (int(x) for x in rng.integers(n_states, size=2))
        if k == count - 1:
            next_state = state  # a step that stays (a wall): the table is read and written
        terminated = bool(k % 2)
        reward = float(np.round(rng.normal(), 3))
        alpha, gamma = alphas[k % len(alphas)], gammas[k % len(gammas)]
        if n_actions is None:
            args = (state, reward, next_state, terminated, alpha, gamma)
        else:
            action = int(rng.integers(n_actions))
            args = [state, action, reward, next_state]
            if with_next_action:
                args.append(None if terminated else int(rng.integers(n_actions)))
            args = tuple(args + [terminated, alpha, gamma])
        cases.append((table, args))
    return cases



def expect_table_brief(got, expected, what, hint="", atol=1e-8, rtol=1e-6, show=2):
    """`expect_table` for long inputs: quotes at most `show` mismatching entries, so that
    the message stays short (added for exercises 04 and 05; `expect_table` is unchanged)."""
    expected = np.asarray(expected, dtype=float)
    got = as_array(got, what, expected.shape)
    close = np.isclose(got, expected, atol=atol, rtol=rtol)
    if close.all():
        return
    wrong = np.argwhere(~close)
    quoted = "; ".join(f"[{', '.join(str(int(i)) for i in index)}] is "
                       f"{number(got[tuple(index)])}, expected "
                       f"{number(expected[tuple(index)])}" for index in wrong[:show])
    more = f" ({len(wrong)} of {got.size} differ)" if len(wrong) > show else ""
    expect(False, f"{what}: {quoted}{more}" + (f". {hint}" if hint else ""))
