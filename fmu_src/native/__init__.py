"""The native contact FMU (FMI 2.0 and 3.0, Model Exchange and Co-Simulation): the C FMI layer in
this folder, built by :mod:`fmu_src.native.build` (see README.md here)."""
