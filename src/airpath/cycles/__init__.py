"""Engine test cycles: normalised WHTC / US FTP tables to the speed, torque and fuel trajectory
the closed loop runs along.

Modules, in pipeline order (rules in ``resources/cycles/SOURCES.md``):

- ``table``: parse and validate the normalised cycle CSV (:class:`NormalisedCycle`);
- ``full_load``: the engine's full-load curve and the WHTC / FTP characteristic speeds;
- ``regulations``: WHTC and FTP denormalisation, motoring rules, ``load_cycle``,
  ``denormalise``;
- ``resample``: 1 Hz to the controller period;
- ``trajectory``: all of the above plus fuel and set-points from the engine's maps.

``cycles`` builds on ``airpath.engine`` (the operating maps); ``engine`` does not import it.
"""
