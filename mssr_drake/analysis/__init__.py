"""The closed loop's analyses: the controller's stability (``stability``, its plots in
``stability_plots``), the loop vectorised over many runs (``batch``), the Monte Carlo
engine (``montecarlo``), the trust policy of a Dask cluster it runs on (``dask_policy``)
and the metrics of a run (``metrics``)."""
