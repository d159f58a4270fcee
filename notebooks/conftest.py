"""Under pytest, notebooks run the quick budget unless RL_COURSE_BUDGET says otherwise.

The nbval kernel is a child process of pytest, so it inherits this variable.
"""

import os

os.environ.setdefault("RL_COURSE_BUDGET", "quick")
