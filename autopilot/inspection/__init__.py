"""Solar-park inspection missions: the ``[inspection]`` mission section, its plan and its reports.

``schema`` holds the typed section, ``geodesy`` the local NED frame, ``park`` the panel rows,
``path`` the smooth planned paths (``Trajectory`` subclasses), ``planner`` turns a mission into an
``InspectionPlan``, ``checks`` validates it, ``coverage`` measures the imaged panel area,
``waypoints`` reads and writes QGroundControl / MAVLink waypoint files, ``export`` writes a plan's
files, ``maps`` draws them and ``cli`` is `formation mission`.  The format: docs/missions.md.
"""
