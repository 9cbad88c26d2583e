"""Physics-engine validation in MuJoCo: feet that can slide, lift and tip, a chair, contacts, and the C
controller in the loop.  EXPERIMENTAL (issue 7 is open): the model and the loop run; the OCP's plans
do not yet stand up in it (the plan ignores the chair's reaction before seat-off), see the notes."""
