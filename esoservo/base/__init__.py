"""What every room of esoservo uses and that knows nothing of FMI, motors or the master: where
things are (paths), the one C compiler driver and its flags (cc), files never half-written
(files), temporary folders and files named after their process (tempdirs), the argument parser
of every command line (arguments: no abbreviated options), the one reader of every TOML file
(tomlfile: too deep a nesting refused). Imports nothing of
ours outside itself."""
