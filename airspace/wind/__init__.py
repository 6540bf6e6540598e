"""Wind: the air mass the aircraft fly in (the ``wind:`` section of a scenario).

``spec`` (the section's model), ``field`` (the wind as an ``AirMass`` resource), ``feature``
(the feature that inserts it). The physics is the core's: ``airspace.systems.air``.
"""
