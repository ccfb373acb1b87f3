"""Report figures (matplotlib object API, no pyplot), one style (:mod:`gqcar.plots.style`).

* :mod:`gqcar.plots.fit`: the paper's Figure 5, step-test data and fit.
"""
