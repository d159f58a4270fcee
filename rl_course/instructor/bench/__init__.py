"""Benchmarks that print figures: ``python -m rl_course.instructor.bench NAME``.

Each prints a table and, as its last line, one JSON object with the figures.
They need stable-baselines3 for the side-by-side comparison
(``pip install -e .[bench]``); students do not.
"""
