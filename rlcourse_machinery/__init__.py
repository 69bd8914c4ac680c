"""rlcourse_machinery: the course's machinery around the `rlcourse` library.

The ``rlcourse`` command (`cli`) and what it runs: the set-up check (`doctor`), JupyterLab
(`lab`), the exercise builder (`exercises`), the grader (`grading`), the benchmarks
(`bench`) and the commands that train and publish the shipped results (`train`). It
uses the library; the library never imports it (the import contract in pyproject.toml,
checked by tests/test_packaging.py). See DEVELOPING.md for the map.
"""
