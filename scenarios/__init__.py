"""The shipped scenarios (one TOML file per set-up, with the CSV tables they name) and, in
studies/, the shipped parameter studies: data, no code. They name our FMUs as ../fmus/X.fmu,
in a checkout the repository's fmus/ folder; from an installed package esoservo.runs.workspace maps
that to ./fmus of the current folder."""
