"""Test support code that must stay independent of the package's own simulators.

:mod:`tests.support.geoacoustic` is the third echo generator of issue 14: built from the
published geoacoustic table of ``../shared/docs/sediment.md``, importing only NumPy.
"""
