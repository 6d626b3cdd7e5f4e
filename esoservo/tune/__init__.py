"""esoservo tune: from a motor's datasheet to a tuned, verified controller.

    motorfile  the motor file (TOML): read and checked, every mistake at once
    nominal    the controller's nominal model derived from the datasheet
    linear     the sampled loop's linear part (python-control): margins, sensitivity, noise to u
    rules      the first proposal of gains and Ts, and the limits no tuning can pass
    refine     short runs of our FMUs until the spec is met (or clearly cannot be)
    report     tuning.md, tuning.json, figures
    motors/    the example motor files shipped with the package (found by name from any folder)
"""

# 1, the share of each spec bound a run is aimed to take (`--target-share`; refine.py): here,
# importing nothing, so that the command line's parser shows it without loading the tune room
DEFAULT_TARGET_SHARE = 0.8
