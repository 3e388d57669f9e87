"""Simulation: procedurally generated MuJoCo worlds, simulated robots and their sensors.

Nothing here imports MuJoCo until a scene is built.
"""
