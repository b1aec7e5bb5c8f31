"""PX4 SITL in the harness: :mod:`.harness` (instances, GCS link, takeoff) and :mod:`.demo`
(``python -m sitl.px4.demo``: the swarm on PX4 end to end)."""
