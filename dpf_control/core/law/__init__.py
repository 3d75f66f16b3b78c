"""The dynamic path-following law: outputs, decoupling and computed torque (:mod:`.decoupling`,
the paper's sections 2.2-2.5), one control step written once for floats and arrays
(:mod:`.control_step`, :mod:`.ops`), the robust and adaptive additions (:mod:`.robust`), the
torque-limited speed plan (:mod:`.speed_plan`), and the controllers that run it for one robot
(:mod:`.controller`) and for arrays of robots (:mod:`.batch_controller`)."""
