"""Wrong and right implementations of every graded item, one module per exercise.

``tests/mutants/exNN_name.py`` defines two lists of ``(problem, label, implementation)``:

    WRONG = [("05.q_learning_update", "bootstraps from a terminal state", bootstraps), ...]
    RIGHT = [("05.q_learning_update", "vectorised, written differently", other_way), ...]

WRONG holds the mistakes students make (at least ten per problem); RIGHT at least one
correct implementation written differently from the solution. `tests/test_mutants.py`
asserts that every wrong one loses points on at least one VISIBLE check (so the student sees
the mistake in the notebook) and that every right one passes every check, hidden included.
"""
