"""cosim: the co-simulation of networked multi-agent learning (3DPG) under Age of Information.

``cosim`` wires the network (``channels``) and the learners (``learners``) together: it
loads scenarios, drives the SimPy lockstep loop, records, analyses and reports.
"""

__version__ = "0.1.0"
