"""Loaded by the tests' child processes during the mutation job's traced baseline only:
tools/mutants_fork.py puts this folder (and tools/) first on their PYTHONPATH then. It
traces the job's files in the child (tools/mutants_child.py)."""

import mutants_child

mutants_child.start()
