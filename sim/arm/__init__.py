"""The arm: reaching a goal among obstacles.

Scenes (:mod:`.scenes`, :mod:`.goals`), the PFNN's features (:mod:`.features`), the guide's
obstacle-aware route (:mod:`.guide`, :mod:`.planner`), the collision-avoiding IK expert
(:mod:`.expert`, :mod:`.clearance`), the PFNN as a policy (:mod:`.policy`), the task that
binds them to the seam (:mod:`.task`), and the run under a goal that moves (:mod:`.follow`,
headless; :mod:`.viewer`, a goal dragged in MuJoCo's viewer).
"""
