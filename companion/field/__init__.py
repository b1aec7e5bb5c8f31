"""The field tools (never fly): ``orbit preflight`` (:mod:`.preflight`, :mod:`.preflight_px4`),
``orbit envelope``, ``orbit analyze`` (:mod:`.analyze`, :mod:`.autopilot_report`), ``orbit replay``,
and the run-record format (:mod:`.record`) that the simulators in ``sitl/`` write too."""
