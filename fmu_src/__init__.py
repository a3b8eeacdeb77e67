"""FMI plumbing over the ski_fmu physics: the variable table, the native C FMUs (fmu_src/native), the container/SSP builders and runners."""
