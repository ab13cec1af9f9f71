"""Files a run reads and writes: run folders and their manifest, plan folders and their
provenance, netCDF datasets, the configuration file."""
