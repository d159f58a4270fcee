"""The instructor's toolbox: what students do not need, and what the student edition leaves out.

- ``release``: the student edition of the notebooks (``student_package``: of the library);
- ``grade``: grading a class's notebooks with the visible and hidden checks;
- ``key``: the checks' answer key (the reference solutions and the formulas of the mistakes);
- ``lesson_index``: which function or class each TODO cell defines, and where the library defines it;
- ``training``, ``ablations``: the full-budget runs behind the shipped weights;
- ``bench``: benchmarks that print figures.

The student edition is ``rl_course`` without this folder: ``python -m rl_course.instructor`` lists the tools.
"""
