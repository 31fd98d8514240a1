"""Gradient-based tuning and analysis of whole walks: parameter spaces (``space``), differentiable
objectives (``objectives``), the optax and CMA-ES loops (``optimize``), sensitivities (``sensitivity``)
and the stride-to-stride Floquet analysis (``floquet``). The notebooks in analysis/notebooks use these."""
