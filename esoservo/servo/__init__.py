"""The servo model that the plant and the controller share, and the paper's values.

Knows nothing of FMI and nothing of either FMU: `esoservo.servo.model` is the motor model's
parameter set and friction law (the plant's true values, or the controller's nominal
ones); `esoservo.servo.paper` holds the numbers of Deng et al. (CCC 2015), written once.
"""
