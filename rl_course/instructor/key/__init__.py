"""The answer key of the checks: reference values and the known mistakes' values, by notebook.

Each function takes a check's parameters, rebuilds that check's inputs with the
check module's own input builders, and returns plain values (NumPy arrays,
floats, dicts of them) that the check compares the student's outputs with. It
holds the solutions, so the student edition leaves this package out and ships
the values the release recorded instead (``rl_course.checks._key``).
"""
