"""Experiments: the scenario schema of ``diagrams/*.yaml``, building and
running a scenario's Drake diagram, and the design-against-truth comparison.
"""
