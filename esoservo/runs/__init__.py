"""Running our scenarios: which builds of our FMUs a run uses (the native counterparts), the
user's work folder, metrics, figures. Uses the master (esoservo.cosim) and the builds; neither
uses this."""
