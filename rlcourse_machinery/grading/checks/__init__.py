"""One module per exercise, each defining ``EXERCISE = Exercise("NN_name", title)``.

Modules are named ``exNN_name.py`` after the exercise notebook ``NN_name.ipynb``.
"""
