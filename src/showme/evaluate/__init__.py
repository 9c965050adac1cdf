"""The SHOWMe evaluation protocol: hand pose, rigid transforms, reconstruction.

Metres and radians inside; results use the report units of the protocol
(cm, mm, degrees, %), each key naming its unit.
"""
