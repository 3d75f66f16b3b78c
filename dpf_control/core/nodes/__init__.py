"""The nodes' pure halves: their parameter tables (:mod:`.controller_params`,
:mod:`.sim_params`, the YAML files written from them in :mod:`.shipped`) and the rules of their
``/diagnostics`` (:mod:`.diagnostics`, :mod:`.sim_diagnostics`). The ROS nodes only wrap them."""
