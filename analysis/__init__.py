"""Analysis of sweep results (``afcjax sweep`` folders): aggregation, confidence intervals, stability maps.

- ``afcjax.sweep.stats``: Wilson score intervals for success probabilities;
- ``afcjax.sweep.maps``: load a sweep folder, aggregate rows over two axes (and
  a facet) into cells, plot heatmaps (``afcjax map``), summary tables.
"""
