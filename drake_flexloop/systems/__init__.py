"""Drake systems of the two-arm rig, one concept per module (docs/design.md).

Each module holds one LeafSystem (or a small family) and is imported by
name, for example ``from drake_flexloop.systems.sensor_model import
SensorModel``. Nothing is imported here, so importing one system does not
pull in the others.
"""
