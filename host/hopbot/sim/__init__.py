"""Executing a plan: multibody simulation, MuJoCo replay and software in the loop.

simulate.py integrates the plan under ideal servos (scipy); mjmodel.py builds
the MuJoCo model; replay.py plays the plan in MuJoCo without firmware; sil.py
runs the firmware in simavr in lockstep with MuJoCo; servocomp.py and
robustness.py build on sil; figures.py plots their results.
"""
