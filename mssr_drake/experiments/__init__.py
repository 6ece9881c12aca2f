"""The paper's experiments as result folders (``pose_control``: fig. 12; ``mapping``: fig.
4–5 and ``mssr map``; ``localization``: fig. 11; ``navigation``: fig. 13–14 and ``mssr
navigate``), the Monte Carlo studies (``studies``) and the random worlds they drive
through (``random_worlds``); and the same on the real robot: ``hardware`` (``mssr hw run``
and ``mssr hw replay``: the closed loop on the hardware station) and ``devices`` (``mssr hw
probe`` and ``mssr hw emulate``: one device read, or stood in for)."""
