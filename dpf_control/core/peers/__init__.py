"""The velocity-level peers the law is compared with: Regulated Pure Pursuit
(:mod:`.pure_pursuit`) and Stanley (:mod:`.stanley`) give ``(v, w)``, a wheel-velocity PI loop
(:mod:`.wheel_pi`) turns it into torques (:mod:`.velocity`); their parameters in
:mod:`.velocity_params`."""
