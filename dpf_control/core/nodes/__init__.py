"""The nodes' pure halves: what ``dpf_controller`` and ``dpf_simulator`` decide, without ROS.

Both: the parameter tables (:mod:`.controller_params`, :mod:`.sim_params`; the YAML files
written from them, :mod:`.shipped`), the rules of their ``/diagnostics`` (:mod:`.diagnostics`,
:mod:`.sim_diagnostics`) and one log throttle (:mod:`.throttle`). The controller: the odometry
answer protocol (:mod:`.answerer`), the desired speed (:mod:`.speed_policy`), a new path and
its markers and speed plan (:mod:`.path_intake`, :mod:`.markers`), made in worker threads
(:mod:`.preparation`, :mod:`.worker`). The simulator: its configuration and engine
(:mod:`.sim_config`, :mod:`.engines`), the stepping and the ruling on commands
(:mod:`.simulation`, :mod:`.lockstep`, :mod:`.pacing`), the combinations it refuses
(:mod:`.plausibility`). Inputs: silenced readers and undecodable messages
(:mod:`.input_health`), two sources of odometry (:mod:`.odometry_sources`). The ROS nodes only
convert messages and keep time.
"""
