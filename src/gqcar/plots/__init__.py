"""Report figures (matplotlib, Agg backend), one consistent style (:mod:`gqcar.plots.style`).

* :mod:`gqcar.plots.fit`: the paper's Figure 5, step-test data and fit.
"""
