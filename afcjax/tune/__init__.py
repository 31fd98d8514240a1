"""Gradient-based tuning and analysis of whole walks: parameter spaces (``space``), differentiable
objectives (``objectives``), the optax and CMA-ES loops (``optimize``), sensitivities (``sensitivity``),
the stride-to-stride Floquet analysis (``floquet``) and the rod-model calibration raced by exact-Jacobian
and finite-difference Levenberg-Marquardt and CMA-ES (``calibration_race``). The notebooks in
analysis/notebooks use these."""
