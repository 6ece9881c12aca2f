"""The paper's experiments as result folders (``pose_control``: fig. 12; ``mapping``: fig.
4–5 and ``mssr map``; ``localization``: fig. 11; ``navigation``: fig. 13–14 and ``mssr
navigate``), the Monte Carlo studies (``studies``) and the random worlds they drive
through (``random_worlds``)."""
