"""The ESOController FMU's model: the extended state observer (eso.py, eqs. 5-6), the sampled
control laws (laws), its variable table and hooks (interface.py) and its C port (c/). No FMI
here: the builds wrap it."""
