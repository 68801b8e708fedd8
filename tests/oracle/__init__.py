"""An independent oracle for the seed pipeline: the thesis's own code, ported.

The 2008 thesis's appendix A.4 ``sonar.py`` (Python 2) ported to Python 3 as
literally as the language allows, with the two libraries it called ported
beside it rather than imported:

* :mod:`.cspline1d` -- ``scipy.signal.bsplines.cspline1d`` as scipy published
  it then (the smoothing cubic B-spline with mirror-symmetric boundaries,
  output in the *input's* dtype);
* :mod:`.hcluster` -- python-cluster's ``HierarchicalClustering`` (single
  linkage, its default) and ``getlevel``;
* :mod:`.thesis_sonar` -- the thesis's ``process()``, ``get_range()`` and
  ``get_depth()``, serial I/O and logging left out.

Nothing here imports :mod:`nimscore`: the oracle is a second reading of the
thesis, not of nimscore's reference (which mirrors the Rust core). Line
numbers ("thesis l. N") are those of the thesis text file the project keeps
(the appendix starts at l. 1307).
"""
