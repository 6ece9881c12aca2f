"""The Monte Carlo studies' names and what each studies, in words: what ``mssr montecarlo``
needs to parse its options, without importing the studies themselves (pydrake and the whole
diagram: a second and more, before the command can start its workers' fork server).
:data:`mssr_drake.experiments.studies.STUDIES` holds the studies, in this order."""

STUDY_DESCRIPTIONS = {
    "ekf": "fig. 11's configurations under random noise and odometry errors",
    "noise": "the final error against the noise level",
    "navigation": "random corridors, success and path length",
    "localization": "random routes on the building's map (--world, --map), ±2% odometry "
                    "errors: the localizer against the truth (--global, --kidnap)",
}
