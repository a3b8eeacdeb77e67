"""Thin pythonfmu adapters over the ski_fmu physics, the C guard, and the FMU/container/SSP builders."""
