"""The closed loop's analyses: the controller's stability (``stability``, its plots in
``stability_plots``), the loop vectorised over many runs (``batch``), the Monte Carlo
engine (``montecarlo``) and the metrics of a run (``metrics``)."""
