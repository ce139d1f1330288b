"""The package as a whole: builds, installs, docs, README, faults, load, two hosts, CPUs."""
