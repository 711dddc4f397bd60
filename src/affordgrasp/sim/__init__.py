"""The simulated ARMAR-6 work cell: robot, objects, boxes, table and head RGB-D camera (MuJoCo).

Import the submodules (``affordgrasp.sim.objects``, ``affordgrasp.sim.cell``,
``affordgrasp.sim.camera``, ``affordgrasp.sim.robot``, ``affordgrasp.sim.pace``); this package
imports nothing heavy itself.
"""
