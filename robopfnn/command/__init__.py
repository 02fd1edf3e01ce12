"""Commands: what a user asks a robot or a character each control step, where it comes from,
and the desired future trajectory made from it (numpy only: it runs on a robot's computer).

- :mod:`robopfnn.command.command`: a :class:`Command` and the :class:`CommandRanges` it must lie in;
- :mod:`robopfnn.command.sources`: command sources behind one interface (a scripted timeline,
  a seeded random timeline, keyboard events, a gamepad);
- :mod:`robopfnn.command.timeline`: timeline files (JSON or CSV);
- :mod:`robopfnn.command.goals`: the arm's goal timelines and their files (a goal that moves);
- :mod:`robopfnn.command.trajectory`: the future trajectory blended towards the command.
"""
