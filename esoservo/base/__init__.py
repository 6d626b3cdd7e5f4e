"""What every room of esoservo uses and that knows nothing of FMI, motors or the master: where
things are (paths), the one C compiler driver and its flags (cc), files never half-written
(files), temporary folders and files named after their process (tempdirs), the argument parser
of every command line (arguments: no abbreviated options). Imports nothing of
ours outside itself."""
