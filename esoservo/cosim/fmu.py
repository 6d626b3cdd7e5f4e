"""The FMU host layer in one import, for code outside esoservo.cosim (and older callers).

Each part has its own module, which code of esoservo.cosim imports directly:

    values      value classes by FMI type and the checks of every value given to a variable
    fmufile     the model description, archive entries and SHA-256 of an FMU file, read once
    fmulog      the FMUs' log messages routed to their instances
    fmi_calls   what differs between FMI 2.0 and 3.0: one small adapter per version
    pool        FMUs extracted and loaded once per process; pythonfmu instances parked
    instance    Instance (one FMU instance, every status checked) and Port (the hot loop)
"""

from .fmufile import model_description as cached_model_description
from .fmulog import STATUS
from .instance import Instance, Port
from .pool import loaded_libraries, release_all
from .values import accepted_range, coerce, parse_value, settable, value_class

__all__ = ["Instance", "Port", "STATUS", "accepted_range", "cached_model_description", "coerce",
           "loaded_libraries", "parse_value", "release_all", "settable", "value_class"]
