"""Moving subtask models between agents: saved files, signatures, and models given exactly.

L-AMDP models depend only on their subtask's abstraction, children and pseudo-reward, so a
model learned on one task can start an agent on another, or survive a change of hierarchy.
"""
