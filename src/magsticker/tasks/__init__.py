"""The paper's four tasks (Section VI) as procedures on the robot's interfaces.

Each module ``magsticker.tasks.<name>`` (key, drawer, ketchup, pipette) holds the task's
procedure, its settings and its stop rules, and talks only to an `Arm`, a `Gripper`, a
`Magnetometer` (and, where it waits with the hand still, a `Clock`), with the library's
contact rules, localizers and sticker specs. Whatever it needs about the world comes in
as arguments: positions a camera would give, sticker descriptions as their user knows
them. It never reads a simulation's truth and imports nothing of ``magsticker.sim``;
the same code runs on hardware. ``grip`` holds the gripper moves the grasping tasks
share. The simulated worlds, their scoring and the ``magsticker demo`` runner live in
`magsticker.repro.demos`; the why and the numbers: docs/notes/design-tasks.md.
"""
