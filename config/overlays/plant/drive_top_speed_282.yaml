# NOT in the thesis - a PLANT variant (config/overlays/plant: the simulated plant changed, no gain touched):
# a pump drive whose top speed is 282.6 rad/s (314 less a 31.4 rad/s dead band), with no dead band - the reference
# that tells what a dead-zone compensation can at best give back (docs/deadzone.md: a DC motor's friction takes its
# dead band off the top speed too).
# An overlay of ch6c_esmobc.yaml: (and of any Ch. 6 scenario) apply it on top - a study case's 'overlay:',
# ./ehs experiment 'overlay:', or ros2 run ... --params-file SCENARIO --params-file THIS.
ehs_plant:
  ros__parameters:
    plant: {input_limit: 282.6}
