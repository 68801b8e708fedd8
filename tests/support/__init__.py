"""Test support code for issue 14 (nothing in the package imports it).

:mod:`tests.support.geoacoustic` is the third echo generator of issue 14, which must stay
independent of the package's own simulators: built from the published geoacoustic table of
``../shared/docs/sediment.md``, importing only NumPy.
:mod:`tests.support.sediment_eval` is issue 14's acceptance harness: it scores the package's
bed reading on all three generators (it imports the package; the package never imports it).
"""
