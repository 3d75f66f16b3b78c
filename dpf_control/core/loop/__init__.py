"""Closed loops without ROS: one robot, controller and plant (:mod:`.closed_loop`), and ``N``
robots at once in numpy (:mod:`.batch`)."""
